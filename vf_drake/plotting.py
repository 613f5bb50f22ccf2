"""Figures of a run, like the paper's Fig. 22.5, 22.8 and 22.10 (matplotlib, no display)."""

import math

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt
import numpy as np


def save(fig, path) -> None:
    """Writes ``fig`` to ``path`` (PNG, PDF or SVG by extension) and closes it."""
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_fixture_errors(logs, path) -> None:
    """Each fixture's error against time, one panel per fixture, every trial overlaid."""
    names = logs[0].meta.get("fixtures", [])
    fig, axes = plt.subplots(max(len(names), 1), 1, figsize=(7, 1.8 * max(len(names), 1) + 0.6))
    axes = np.atleast_1d(axes)
    for i, (ax, name) in enumerate(zip(axes, names)):
        for log in logs:
            ax.plot(log.t, np.abs(log.fixture_errors[:, i]) * 1e3, lw=0.8)
        ax.set_ylabel(f"|{name}| (mm or mrad)")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(logs[0].meta.get("scenario", ""))
    save(fig, path)


def plot_virtual_rcm(task, logs, kinematics, path) -> None:
    """Fig. 22.8: a shaft point's path against the desired circle, and the error profiles."""
    log = logs[0]
    tips = [kinematics(task.tip, q) for q in log.q]
    offset = task.config.shaft_point
    points = np.array([k.p_WF - offset * k.axis_W for k in tips])
    d = task.direction_W
    center = task.pivot_W - offset * math.cos(task.angle) * d
    radius = offset * math.sin(task.angle)
    a = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = a - d * (d @ a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    theta = np.linspace(0, 2 * math.pi, 200)
    metrics = task.metrics(log, kinematics)
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.5))
    rel = points - center
    left.plot(rel @ e1 * 1e3, rel @ e2 * 1e3, lw=1.0, label="shaft point (robot)")
    left.plot(radius * np.cos(theta) * 1e3, radius * np.sin(theta) * 1e3, "k:", label="desired")
    left.set_aspect("equal")
    left.set_xlabel("mm")
    left.set_ylabel("mm")
    left.set_title(f"shaft point {offset * 1e3:.0f} mm above the tip, seen along d̂")
    left.legend(loc="upper right", fontsize=8)
    right.plot(log.t, metrics["pivot_error"].values, label="pivot error (mm)")
    twin = right.twinx()
    twin.plot(log.t, metrics["cone_angle_error"].values, "C1", label="cone angle error (deg)")
    right.set_xlabel("time (s)")
    right.set_ylabel("pivot error (mm)")
    twin.set_ylabel("cone angle error (deg)", color="C1")
    right.set_title("error profiles")
    save(fig, path)
