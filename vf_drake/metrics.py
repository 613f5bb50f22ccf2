"""The metrics of a run, as written by ``--metrics`` (JSON) and printed as a table.

Layout::

    {"scenario", "trials", "ticks",
     "tick_time_us": {"median", "p99"},
     "status_counts": {REASON: count},             # every non-OK tick, by reason
     "first_reports": {REASON: {"t", "seed", "fixtures", "message",   # why: its first tick
                                "last": {"t", "seed", "fixtures", "message"}}},  # and last
     "beyond_tolerance": {FIXTURE: {"ticks", "of", "max", "unit",     # fixtures not held
                                    "recovering_ticks", "recovering_from"}},
     "at_joint_limits": {"JOINT (lower|upper)": {"ticks", "of", "first_t", "seed"}},
     "errors": {NAME: {"mean", "std", "max", "unit"}},
     "values": {NAME: {"mean", "std", "max", "unit"}},
     "tremor_attenuation_db": {"mean", "std", "min", "unit", "band_hz", "frame",
                               "lower_bound"} or null,
     "tremor_attenuation_angular_db": (the same, for rotation) or null}

For each error, ``mean`` and ``std`` are across trials of each trial's mean (the paper reports
five trials so), and ``max`` is the largest value over all ticks of all trials. Every fixture's
error is included (mm or deg) as its size, :meth:`~vf_drake.fixtures.base.Fixture.error_size`
(|error|; for a plane's half-space, the depth below it), with the task's own metrics. The tremor
attenuation (dB, across trials; ``min`` is the worst trial) is from :mod:`vf_drake.tremor`.

``first_reports`` gives, for each reason in ``status_counts``, its first tick (``t`` in s, in
the first trial it came in, by ``seed``), the fixtures involved and the controller's message
(e.g. which bounds conflict), and the same for its last tick (``last``, in the last trial it
came in), which the summary prints when its message differs: a brief early fault does not
hide a later one of the same reason.

``beyond_tolerance`` lists the fixtures whose logged error was outside the fixture's tolerance
(:meth:`~vf_drake.fixtures.base.Fixture.violation`) by more than the solver's accepted slack
(``safety.bound_tolerance``) on some tick. A fixture that takes over outside its tolerance (a
phase's fixture, where the last phase left the tool) and approaches it until it gets within is
*recovering*: those ticks — at the start of each stretch the fixture is active, while its
excess only shrinks — are counted apart (``recovering_ticks``; ``recovering_from``, the largest
excess, mm or deg; the summary prints them as "approaching"). The others are ``ticks`` of
``of``, and ``max`` their largest excess: where the robot lagged its command, a step's
linearisation missed (a long control period), or the fixture never got within (bounds in
conflict, a hold, a start beyond the fixture's capture distance).

``at_joint_limits`` lists the joints whose reading came within :data:`AT_LIMIT` of a position
limit: ``ticks`` of ``of`` read ticks, first at ``first_t`` (s) in the trial of ``seed``. The
step stops there with every tick OK, so a path out of reach stalls without a hold; this says
which joint stopped it. Fixture errors of a fixture without one of its own (``has_error``
false: an objective term, a speed cap) are left out.
"""

import math

import numpy as np

from vf_drake.safety import Status
from vf_drake.tasks.base import Series
from vf_drake.tremor import TremorAttenuation


def ComputeMetrics(
    scenario, logs, task, kinematics, fixtures=None, joint_limits=None, *, fixture_errors=None
) -> dict:
    """Returns the metrics dict of the trials ``logs`` of ``scenario`` (see the module doc).

    ``fixtures`` are the controller's (the task's and the scenario's ``keep_clear:`` ones); by
    default the task's own. ``joint_limits`` (the controller's
    :class:`~vf_drake.fixtures.joint_limits.JointLimits`) gives ``at_joint_limits``: which
    joints the robot's readings put on a position limit, on how many ticks, first when.
    ``fixture_errors``, one (k, F) array per log, replaces the logged errors in the
    ``fixture.*`` metrics and ``beyond_tolerance`` (the robot's, where the logged ones are
    the command's: :func:`~vf_drake.simulation.RobotFixtureErrors`).
    """
    if fixtures is None:
        fixtures = [f for p in task.phases() for f in p.fixtures]
    fixtures = {f.name: f for f in fixtures}
    per_trial: list[dict] = []
    excesses = {}  # fixture name: [(excess beyond, excess recovering, ticks) of each trial]
    slack = scenario.safety.bound_tolerance
    for j, log in enumerate(logs):
        series = {}
        errors = log.fixture_errors if fixture_errors is None else fixture_errors[j]
        for i, name in enumerate(log.meta.get("fixtures", [])):
            logged = errors[:, i]
            column = logged[np.isfinite(logged)]
            fixture = fixtures.get(name)
            if fixture is None:  # a log of another task's fixture: its size in SI units
                series[f"fixture.{name}"] = Series(np.abs(column), "m or rad")
                continue
            if not fixture.has_error:
                continue
            scale, unit = fixture.error_unit
            series[f"fixture.{name}"] = Series(fixture.error_size(column) * scale, unit)
            excesses.setdefault(name, []).append((*_Excess(fixture, logged, slack), column.size))
        series.update(task.metrics(log.robot_read(), kinematics))
        per_trial.append(series)
    status = np.concatenate([log.status[:, 0] for log in logs]).astype(int)
    tick_us = np.concatenate([log.status[:, 2] for log in logs])
    ticked = [log.status[log.status[:, 2] > 0] for log in logs]
    solver_called = np.concatenate([s[:, 4] for s in ticked])
    bound_active = np.concatenate([s[:, 5] for s in ticked])
    tick_us = tick_us[tick_us > 0]
    counts = {}
    for code in np.unique(status):
        if code != Status.OK:
            counts[Status(code).reason] = int(np.sum(status == code))
    result = {
        "scenario": scenario.name,
        "trials": len(logs),
        "ticks": int(sum(log.ticks for log in logs)),
        "tick_time_us": {
            "median": _float(np.median(tick_us)) if tick_us.size else None,
            "p99": _float(np.percentile(tick_us, 99)) if tick_us.size else None,
        },
        "status_counts": counts,
        "first_reports": _FirstReports(logs),
        "beyond_tolerance": _BeyondTolerance(excesses, fixtures),
        "at_joint_limits": _AtJointLimits(logs, joint_limits) if joint_limits else {},
        # Ticks whose step is not the objective's own minimiser (a bound or the box binds, or
        # the solver ran), and ticks on which the Drake solver ran (vf_drake.program).
        "bound_active_share": _float(np.mean(bound_active)) if bound_active.size else None,
        "solver_call_share": _float(np.mean(solver_called)) if solver_called.size else None,
        "errors": {},
        "values": {},
    }
    names = sorted({name for trial in per_trial for name in trial})
    for name in names:
        runs = [trial[name] for trial in per_trial if name in trial]
        means = [float(np.mean(s.values)) for s in runs if np.size(s.values)]
        peaks = [float(np.max(s.values)) for s in runs if np.size(s.values)]
        if not means:
            continue
        result[runs[0].group][name] = {
            "mean": _float(np.mean(means)),
            "std": _float(np.std(means)),
            "max": _float(max(peaks)),
            "unit": runs[0].unit,
        }
    read = [log.robot_read() for log in logs]
    result.update(TremorAttenuation(read, task.command_frame(), kinematics))
    return result


#: How near its position limit (rad or m) a joint reads to count as on it: a kinematic robot
#: stops on the limit exactly, a servo within microns of it.
AT_LIMIT = 1e-5


def _AtJointLimits(logs, limits) -> dict:
    """``{"joint (lower|upper)": {"ticks", "of", "first_t", "seed"}}``: the joints whose reading
    was within :data:`AT_LIMIT` of a position limit, over the trials' read ticks. A path out of
    reach stalls there with every tick OK: this says why."""
    out = {}
    total = 0
    for log in logs:
        read = log.robot_read()
        total += len(read.t)
        names = log.meta.get("joints") or [f"q{j}" for j in range(read.q.shape[1])]
        seed = log.meta.get("seed")
        for side, on in (
            ("lower", read.q <= limits.lower + AT_LIMIT),
            ("upper", read.q >= limits.upper - AT_LIMIT),
        ):
            for j in np.flatnonzero(on.any(axis=0)).tolist():
                first = {"ticks": 0, "first_t": float(read.t[np.argmax(on[:, j])])}
                entry = out.setdefault(f"{names[j]} ({side})", {**first, "seed": seed})
                entry["ticks"] += int(on[:, j].sum())
    for entry in out.values():
        entry["of"] = total
    return out


def _FirstReports(logs) -> dict:
    """Each reason's first and last report (``first_reports``), from the trials' logs in
    order."""
    out = {}
    for log in logs:
        seed = log.meta.get("seed")
        for entry in log.meta.get("first_reports", []):  # absent from older logs
            if entry["reason"] not in out:
                out[entry["reason"]] = _Report(entry, seed)
            # Older logs kept the first alone.
            out[entry["reason"]]["last"] = _Report(entry.get("last", entry), seed)
    return out


def _Report(entry: dict, seed) -> dict:
    return {
        "t": entry["t"],
        "seed": seed,
        "fixtures": entry["fixtures"],
        "message": entry["message"],
    }


def _Excess(fixture, errors: np.ndarray, slack: float) -> tuple[np.ndarray, np.ndarray]:
    """The excesses (SI) beyond the fixture's tolerance of the logged ``errors`` (NaN while the
    fixture is not active), split: (beyond, recovering) — recovering at the start of each
    active stretch while the excess only shrinks (within ``slack``) until it gets within the
    tolerance; beyond otherwise, the start of a stretch that never got within included (a
    fixture held outside, by a conflict or a hold, or left to the user beyond its capture
    distance)."""
    beyond, recovering = [], []
    approach, last = [], math.inf  # this stretch's excesses so far while only shrinking
    starting = True
    for e in errors.tolist():
        if not math.isfinite(e):  # the fixture's phase is not active: a new stretch next
            beyond += approach
            approach, starting, last = [], True, math.inf
            continue
        x = fixture.violation(e)
        if x <= slack:
            recovering += approach  # it got within: those ticks were its approach
            approach, starting = [], False
        elif starting and x <= last + slack:
            approach.append(x)
            last = x
        else:
            beyond += approach + [x]
            approach, starting = [], False
    beyond += approach  # a stretch still outside when the log ends
    return np.array(beyond), np.array(recovering)


def _BeyondTolerance(excesses: dict, fixtures: dict) -> dict:
    """The ``beyond_tolerance`` entry from each fixture's per-trial :func:`_Excess`."""
    out = {}
    for name, trials in excesses.items():
        beyond = np.concatenate([t[0] for t in trials])
        recovering = np.concatenate([t[1] for t in trials])
        if not (beyond.size or recovering.size):
            continue
        scale, unit = fixtures[name].error_unit
        out[name] = {
            "ticks": int(beyond.size),
            "of": int(sum(t[2] for t in trials)),
            "max": float(beyond.max(initial=0.0)) * scale,
            "unit": unit,
            "recovering_ticks": int(recovering.size),
            "recovering_from": float(recovering.max(initial=0.0)) * scale,
        }
    return out


def FormatMetrics(metrics: dict) -> str:
    """The metrics as a plain-text table, for the terminal."""
    lines = [
        f"scenario {metrics['scenario']}: {metrics['trials']} trial(s), {metrics['ticks']} ticks",
        f"tick time: median {_fmt(metrics['tick_time_us']['median'])} µs, "
        f"p99 {_fmt(metrics['tick_time_us']['p99'])} µs",
    ]
    active, called = metrics.get("bound_active_share"), metrics.get("solver_call_share")
    if active is not None and called is not None:
        lines[-1] += (
            f"; a bound was active on {100 * active:.1f} % of ticks, "
            f"the solver called on {100 * called:.1f} %"
        )
    for key, label in (
        ("tremor_attenuation_db", "tremor attenuation"),
        ("tremor_attenuation_angular_db", "angular tremor attenuation"),
    ):
        figure = metrics.get(key)
        if figure:
            at_least = "≥ " if figure.get("lower_bound") else ""  # absent from older metrics
            lines.append(
                f"{label} ({figure['band_hz'][0]:g}–{figure['band_hz'][1]:g} Hz, "
                f"{figure['frame']}): mean {at_least}{_fmt(figure['mean'])} dB, "
                f"worst trial {at_least}{_fmt(figure['min'])} dB"
            )
    counts = metrics["status_counts"]
    lines.append(
        "holds: " + (", ".join(f"{k} {v}" for k, v in counts.items()) if counts else "none")
    )
    for reason, first in metrics.get("first_reports", {}).items():
        lines.append(f"  first {reason} {_When(first)}")
        last = first.get("last")
        if last and last["message"] != first["message"]:
            lines.append(f"  last {reason} {_When(last)}")
    beyond = metrics.get("beyond_tolerance", {})
    left = [
        f"{name} on {b['ticks']} of {b['of']} ticks (by up to {_fmt(b['max'])} {b['unit']})"
        for name, b in beyond.items()
        if b["ticks"]
    ]
    lines.append("beyond tolerance: " + (", ".join(left) or "none"))
    recovered = [
        f"{name} from {_fmt(b['recovering_from'])} {b['unit']} over {b['recovering_ticks']} ticks"
        for name, b in beyond.items()
        if b["recovering_ticks"]
    ]
    if recovered:
        lines.append("taken over outside tolerance, approaching it: " + ", ".join(recovered))
    limits = metrics.get("at_joint_limits")  # absent from older metrics
    if limits is not None:
        at = [
            f"{name} on {e['ticks']} of {e['of']} ticks (from {e['first_t']:.4g} s, seed "
            f"{e['seed']})"
            for name, e in limits.items()
        ]
        lines.append("at joint limits: " + (", ".join(at) or "none"))
    width = max((len(n) for g in ("errors", "values") for n in metrics[g]), default=10)
    header = f"{'metric':<{width}}  {'mean':>10}  {'std':>10}  {'max':>10}  unit"
    for group in ("errors", "values"):
        if metrics[group]:
            lines += ["", header, "-" * len(header)]
            for name, m in metrics[group].items():
                lines.append(
                    f"{name:<{width}}  {_fmt(m['mean']):>10}  {_fmt(m['std']):>10}  "
                    f"{_fmt(m['max']):>10}  {m['unit']}"
                )
    return "\n".join(lines)


def _When(report: dict) -> str:
    """A first or last report's "at 1.2 s (seed 0): why"."""
    why = f": {report['message']}" if report["message"] else ""
    return f"at {report['t']:.4g} s (seed {report['seed']}){why}"


def _float(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _fmt(x) -> str:
    if x is None:
        return "-"
    return f"{x:.4g}"
