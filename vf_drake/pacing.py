"""Real-time pacing by spinning: the loop waits for each tick's wall-clock time in a busy loop.

Drake's own pacing (``Simulator.set_target_realtime_rate``) sleeps until each step's wall-clock
time. While a process sleeps its core idles, and the next tick starts cold: on this 2-core VM
a virtual-RCM tick replayed back to back costs 78 µs, 134 µs after an 800 µs sleep between
ticks and 106 µs after an 800 µs spin. A sleep may also wake late. With a robot over LCM,
where the state goes stale three periods after it is sent, late ticks are held ticks.
:class:`SpinPacer` keeps the controller's core busy instead, as real-time control loops on a
dedicated core do. It costs that core all of its time; ``plant.pacing: sleep`` gives it back.
"""

import math
import time

from vf_drake.checks import finite_positive

#: ``plant.pacing`` choices: busy-wait for each step (``spin``) or Drake's sleeping pacing.
PACINGS = ("spin", "sleep")

#: The longest the loop goes without stopping (s of simulated time). Each stop handles the
#: LCM messages that came while it waited, so a tick's robot state is at most this old,
#: whatever the control period.
POLL_PERIOD = 1e-3


class SpinPacer:
    """Advances a Simulator at a real-time rate, busy-waiting for each stop's wall-clock time.

    ``AdvanceTo`` stops at every tick k·h and at least every :data:`POLL_PERIOD` between
    ticks. At each stop it waits in a busy loop until ``rate`` × the wall time since
    ``Initialize`` catches up. A loop that has fallen behind (a stall) runs its steps back to
    back until it catches up, as Drake's pacing does. The controller's wall-clock check holds
    those ticks (:class:`~vf_drake.controller.VirtualFixtureController`, ``wall_clock``).

    Args:
        simulator: The Simulator. Its own real-time rate is set to 0 here (no sleeping).
        period: The control period h (s), > 0.
        rate: Simulated seconds per wall-clock second (1.0: real time), > 0.
        clock: The wall clock (s), monotonic; ``time.perf_counter`` by default.
    """

    def __init__(self, simulator, period: float, rate: float = 1.0, *, clock=time.perf_counter):
        self._simulator = simulator
        self._period = finite_positive(period, "the control period", "s", error=ValueError)
        self._rate = finite_positive(rate, "the real-time rate", error=ValueError)
        self._splits = max(1, math.ceil(self._period / POLL_PERIOD - 1e-9))
        self._clock = clock
        self._start = None
        simulator.set_target_realtime_rate(0.0)

    def Initialize(self) -> None:
        """Initializes the simulator and starts the wall clock at its time."""
        self._simulator.Initialize()
        self._start = self._clock() - self._simulator.get_context().get_time() / self._rate

    @property
    def wall_start(self) -> float | None:
        """The wall-clock time (s, on ``clock``) that simulated time 0 is paced from; None
        before :meth:`Initialize`. Stop t waits until ``wall_start + t / rate``."""
        return self._start

    def AdvanceTo(self, t_final: float) -> None:
        """Advances to ``t_final`` (s), each stop no sooner than its wall-clock time."""
        if self._start is None:
            raise RuntimeError("SpinPacer.AdvanceTo before Initialize")
        t = self._simulator.get_context().get_time()
        while t < t_final:
            deadline = self._start + t / self._rate
            while self._clock() < deadline:
                pass
            t = min(t_final, self.NextStop(t))
            self._simulator.AdvanceTo(t)

    def NextStop(self, t: float) -> float:
        """The first stop after ``t`` (s). Ticks are stops n·h exactly, as Drake times its
        periodic events, so that rounding never puts a stop just past a tick."""
        h = self._period
        n = math.floor(t / h + 1e-9)
        j = math.floor((t - n * h) / h * self._splits + 1e-9) + 1
        return (n + 1) * h if j >= self._splits else n * h + j * h / self._splits
