"""Real-time pacing by spinning: each step waits for its wall-clock time in a busy loop.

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


class SpinPacer:
    """Advances a Simulator at a real-time rate, busy-waiting for each step's wall-clock time.

    ``AdvanceTo`` stops at every multiple of ``step`` of simulated time. At each one it waits
    in a busy loop until ``rate`` × the wall time since ``Initialize`` catches up. A loop that
    has fallen behind (a stall) runs its steps back to back until it catches up, as Drake's
    pacing does. The controller's wall-clock check holds those ticks
    (:class:`~vf_drake.controller.VirtualFixtureController`, ``wall_clock``).

    Args:
        simulator: The Simulator. Its own real-time rate is set to 0 here (no sleeping).
        step: Simulated time between the waits (s), > 0: the control period.
        rate: Simulated seconds per wall-clock second (1.0: real time), > 0.
        clock: The wall clock (s), monotonic; ``time.perf_counter`` by default.
    """

    def __init__(self, simulator, step: float, rate: float = 1.0, *, clock=time.perf_counter):
        self._simulator = simulator
        self._step = finite_positive(step, "the pacing step", "s", error=ValueError)
        self._rate = finite_positive(rate, "the real-time rate", error=ValueError)
        self._clock = clock
        self._start = None
        simulator.set_target_realtime_rate(0.0)

    def Initialize(self) -> None:
        """Initializes the simulator and starts the wall clock at its time."""
        self._simulator.Initialize()
        self._start = self._clock() - self._simulator.get_context().get_time() / self._rate

    def AdvanceTo(self, t_final: float) -> None:
        """Advances to ``t_final`` (s), each step no sooner than its wall-clock time."""
        if self._start is None:
            raise RuntimeError("SpinPacer.AdvanceTo before Initialize")
        context = self._simulator.get_context()
        t = context.get_time()
        while t < t_final:
            deadline = self._start + t / self._rate
            while self._clock() < deadline:
                pass
            # The next multiple of the step (a grid, so that rounding never drifts).
            t = min(t_final, (math.floor(t / self._step + 1e-9) + 1) * self._step)
            self._simulator.AdvanceTo(t)
