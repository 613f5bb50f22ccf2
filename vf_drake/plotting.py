"""Figures of a run, like the paper's Fig. 22.5, 22.8 and 22.10 (matplotlib, no display)."""

import math

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt
import numpy as np

from vf_drake.fixtures.base import ERROR_UNITS


def save(fig, path) -> None:
    """Writes ``fig`` to ``path`` (PNG, PDF or SVG by extension) and closes it."""
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_fixture_errors(logs, path) -> None:
    """Each fixture's signed error against time, one panel per fixture, every trial overlaid,
    in the unit the log names for it (SI for a log that names none)."""
    names = logs[0].meta.get("fixtures", [])
    units = logs[0].meta.get("fixture_units", [])
    units = [units[i] if i < len(units) else "m or rad" for i in range(len(names))]
    shown = [i for i, unit in enumerate(units) if unit is not None]  # None: no error of its own
    count = max(len(shown), 1)
    fig, axes = plt.subplots(count, 1, figsize=(7, 1.8 * count + 0.6))
    axes = np.atleast_1d(axes)
    for ax, i in zip(axes, shown):
        name, unit = names[i], units[i]
        scale = ERROR_UNITS.get(unit, 1.0)  # the log's meta["fixture_units"], from SI
        for log in logs:
            ax.plot(log.t, log.fixture_errors[:, i] * scale, lw=0.8)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_ylabel(f"{name} ({unit})")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(logs[0].meta.get("scenario", ""))
    save(fig, path)


def plot_virtual_rcm(task, logs, kinematics, path) -> None:
    """Fig. 22.8: a shaft point's path against the desired circle, and the error profiles.

    Left (3-D, mm relative to P_t): trial 0's shaft point ``task.config.shaft_point`` up the
    shaft against the circle it should follow (dots), the tip — the virtual RCM — at every tick,
    the cone axis and the tool at a few instants. Right: the pivot error (mm) and the cone angle
    error (deg) against time for every trial, on log scales, with ε dashed.

    Args:
        task: The :class:`~vf_drake.tasks.virtual_rcm.VirtualRcm` task.
        logs: The trials' :class:`~vf_drake.logs.TrialLog`.
        kinematics: ``kinematics(frame, q) -> FrameKinematics`` on the controller's plant.
        path: The image file to write.
    """
    from vf_drake.geometry import perpendicular_basis

    log = logs[0]
    tips = [kinematics(task.tip, q) for q in log.q]
    offset = task.config.shaft_point
    origin = task.pivot_W
    tip_mm = (np.array([k.p_WF for k in tips]) - origin) * 1e3
    shaft_mm = tip_mm - offset * 1e3 * np.array([k.axis_W for k in tips])
    center, normal, radius = task.desired_circle()
    B = perpendicular_basis(normal).T  # two unit vectors ⊥ d̂
    theta = np.linspace(0.0, 2.0 * math.pi, 72, endpoint=False)
    circle_mm = (
        center - origin + radius * (np.outer(np.cos(theta), B[0]) + np.outer(np.sin(theta), B[1]))
    ) * 1e3

    fig = plt.figure(figsize=(12, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.scatter(*circle_mm.T, s=6, color="k", label="desired shaft point")
    ax.plot(*shaft_mm.T, lw=1.2, color="C0", label="shaft point (robot)")
    ax.scatter(*tip_mm[:: max(len(tips) // 200, 1)].T, s=4, color="C3", label="tip (virtual RCM)")
    axis_end = (center - origin) * 1e3 * 1.3
    ax.plot(*np.vstack((np.zeros(3), axis_end)).T, "k--", lw=0.8, label="cone axis")
    for i in np.linspace(0, len(tips) - 1, 9).astype(int):
        ax.plot(*np.vstack((tip_mm[i], shaft_mm[i])).T, color="0.65", lw=0.7)
    ax.set_box_aspect(np.ptp(np.vstack((circle_mm, shaft_mm, [[0.0, 0.0, 0.0]])), axis=0))
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.set_title(f"shaft point {offset * 1e3:.0f} mm up the shaft; the tip stays on P_t")
    ax.legend(loc="upper left", fontsize=7)

    top = fig.add_subplot(2, 2, 2)
    bottom = fig.add_subplot(2, 2, 4, sharex=top)
    floor = 1e-7  # log scales: exact zeros drawn at the floor
    for k, trial in enumerate(logs):
        m = task.metrics(trial, kinematics)
        pivot, cone = m["pivot_error"].values, m["cone_angle_error"].values
        top.plot(trial.t, np.maximum(pivot, floor), lw=0.6, label=f"trial {k}: {pivot.mean():.1e}")
        bottom.plot(trial.t, np.maximum(cone, floor), lw=0.6, label=f"{cone.mean():.1e}")
    top.axhline(task.config.tolerance * 1e3, color="k", ls="--", lw=0.8, label="ε")
    bottom.axhline(task.config.tolerance_deg, color="k", ls="--", lw=0.8, label="ε")
    for a, label in ((top, "pivot error (mm)"), (bottom, "cone angle error (deg)")):
        a.set_yscale("log")
        a.set_ylabel(label)
        a.legend(loc="lower right", fontsize=6, ncol=3, title="mean", title_fontsize=6)
    top.set_title("error profiles (encoder kinematics)")
    bottom.set_xlabel("time (s)")
    save(fig, path)
