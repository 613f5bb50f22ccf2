"""Part (b) on hardware's terms: the tick with the robot in another process, over LCM.

``vf-drake robot-driver`` runs the scenario's dynamic robot in a child process; the scenario
runs here in ``lcm`` mode against it over UDP multicast (a port of its own, on this host only),
both paced at real time, as with a real robot. The tick's median and p99 are the controller's
own work, as in the simulation loop. Between ticks this process waits out the period instead
of stepping the plant: once spinning and once sleeping (``plant.pacing``,
:mod:`vf_drake.pacing`). Also reported: the holds (a state older than the timeout, three
periods by default, is stale) and the commands sent and withheld, and whether the task got
done at the speed asked (the task's own values, e.g. the cone's revolutions).
"""

import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from vf_drake.bench.setup import PERIOD, TimingStats
from vf_drake.pacing import PACINGS

#: The scenarios measured over LCM.
LCM_LOOP_SCENARIOS = ("virtual_rcm",)

#: How long the controller waits for the driver's first state (s): the child starts Python
#: and pydrake first.
FIRST_STATE_TIMEOUT = 30.0


def MeasureLcmLoop(paths, *, duration: float, warmup_ticks: int, progress=print) -> dict:
    """Runs each scenario of ``paths`` whose name is in :data:`LCM_LOOP_SCENARIOS` against its
    driver, once with each pacing of :data:`~vf_drake.pacing.PACINGS`; returns ``{name:
    {pacing: {"median_us", "moving_median_us" (of the ticks that moved), "p99_us", "ticks",
    "ticks_run", "holds", "published", "withheld", "simulated_s", "wall_s", "values",
    "errors"}}}`` (or ``{pacing: {"error": msg}}``)."""
    results = {}
    for path in paths:
        name = Path(path).stem
        if name not in LCM_LOOP_SCENARIOS:
            continue
        results[name] = {}
        for pacing in PACINGS:
            r = _AgainstDriver(path, pacing, duration, warmup_ticks)
            results[name][pacing] = r
            label = f"{name} ({pacing})"
            if "error" in r:
                progress(f"  over LCM {label:<25} skipped: {r['error']}")
                continue
            progress(
                f"  over LCM {label:<25} median {r['median_us']:7.1f} µs  "
                f"p99 {r['p99_us']:8.1f} µs  holds {r['holds']}  "
                f"({r['simulated_s']:g} s at real time)"
            )
    return results


def _AgainstDriver(path, pacing: str, duration: float, warmup_ticks: int) -> dict:
    """One run of the scenario ``path`` in lcm mode, paced by ``pacing``, against a
    ``vf-drake robot-driver`` child process on a port of its own."""
    from vf_drake.errors import VfDrakeError, first_line
    from vf_drake.scenario import LoadScenario
    from vf_drake.simulation import RunScenario

    url = f"udpm://239.255.76.67:{random.randrange(7700, 9700)}?ttl=0"
    driver = subprocess.Popen(
        [sys.executable, "-m", "vf_drake.cli", "robot-driver", str(path)]
        + ["--lcm-url", url, "--duration", str(duration + 2 * FIRST_STATE_TIMEOUT)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        scenario = LoadScenario(path, control_period=PERIOD, duration=duration)
        scenario.plant.mode, scenario.plant.lcm_url = "lcm", url
        scenario.plant.first_state_timeout = FIRST_STATE_TIMEOUT
        scenario.plant.pacing = pacing
        start = time.perf_counter()
        run = RunScenario(scenario, trials=1, progress=False)
        wall = time.perf_counter() - start
    except (VfDrakeError, RuntimeError) as e:
        return {"error": first_line(e)}
    finally:
        driver.terminate()
        driver.communicate(timeout=30)
    return _LoopStats(run, warmup_ticks, wall)


def _LoopStats(run, warmup_ticks: int, wall: float) -> dict:
    log = run.logs[0]
    tick_us = log.status[:, 2]
    ran = np.flatnonzero(tick_us > 0)
    kept = ran[warmup_ticks:] if len(ran) > warmup_ticks else ran
    timed = TimingStats(tick_us[kept])
    # A held tick skips the step (cheaper): the median of the ticks that moved, apart.
    moving = kept[log.status[kept, 0] <= 1]
    robot = run.simulations[0].hardware
    return {
        "median_us": timed["median_us"],
        "moving_median_us": TimingStats(tick_us[moving])["median_us"],
        "p99_us": timed["p99_us"],
        "ticks": timed["samples"],  # after the warm-up
        "ticks_run": len(ran),
        "holds": int(np.sum(log.status[ran, 0] > 1)),  # of ticks_run
        "published": robot.publisher.published,
        "withheld": robot.publisher.withheld,
        "simulated_s": float(log.t[-1]),
        "wall_s": wall,
        "values": {k: v["mean"] for k, v in run.metrics["values"].items()},
        "errors": {k: v["max"] for k, v in run.metrics["errors"].items()},
    }
