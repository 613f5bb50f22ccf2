"""The benchmark's printed tables and its check against the targets of issue 8.

:func:`FormatReport` lays part (a) out like the paper's sentence — constraints → time on a
Pentium IV (8 → 4.1 ms, 16 → 7.2 ms, 32 → 14.3 ms) — with our columns beside it, then the
scenario ticks and the peers. :func:`Targets` compares the measured medians with the issue's
targets; it only reads the results (nothing here is measured or assumed).
"""

import math

from vf_drake.bench.peers import OURS

#: The issue's targets: controller tick medians (µs), real-time factor, growth, ratio.
RCM_TICK_LIMIT_US = 100.0
SUTURING_TICK_LIMIT_US = 150.0
REAL_TIME_FACTOR_MIN = 8.0
EXACT_GROWTH_LIMIT = 1.2
MINK_RATIO_LIMIT = 1.3
#: "Holding the bound exactly": our largest distance beyond ε (m).
EXACT_VIOLATION_LIMIT = 1e-6
#: A phase needs this many ticks for its median to count as its substep's tick time.
MIN_PHASE_TICKS = 10

_REPRESENTATION_LABELS = {"polyhedral": "poly", "paper_sphere": "n×m", "exact": "exact"}
_PEER_LABELS = {
    "ours": "vf_drake, exact ball",
    "ours_polyhedral": "vf_drake, polyhedral ball",
    "ours_free": "vf_drake, no ball",
    "drake_diffik": "Drake DoDifferentialInverseKinematics (no ball)",
    "mink": "mink solve_ik (daqp), polyhedral ball",
    "mink_inscribed": "mink solve_ik (daqp), polyhedral ball inscribed",
}
#: How the ratio column names the method of ours a peer is compared with.
_SHORT = {"ours": "exact", "ours_polyhedral": "poly", "ours_free": "free"}


def Targets(results: dict) -> dict:
    """Each target of issue 8: ``{"value", "limit", "met", "detail"}``; ``met`` is None when the
    bench could not measure it (a scenario absent, mink not installed)."""
    ticks = results.get("ticks", {})
    targets = {}

    rcm = ticks.get("virtual_rcm", {})
    warm = rcm.get("back_to_back_median_us")
    targets["virtual_rcm_tick_median_us"] = _target(
        rcm.get("median_us"),
        RCM_TICK_LIMIT_US,
        "≤",
        "virtual_rcm: pivot ball and cone on the tool tip, exact bounds, in the simulation loop"
        + (f" (back to back {warm:.0f} µs)" if warm else ""),
    )

    heaviest, phase = None, None
    for name, stats in ticks.get("suturing", {}).get("phases", {}).items():
        if stats["ticks"] >= MIN_PHASE_TICKS and (
            heaviest is None or stats["median_us"] > heaviest
        ):
            heaviest, phase = stats["median_us"], name
    reached = len(ticks.get("suturing", {}).get("phases", {}))
    detail = f"substep '{phase}' ({reached} substeps reached)" if phase else "not run"
    targets["suturing_heaviest_substep_median_us"] = _target(
        heaviest, SUTURING_TICK_LIMIT_US, "≤", detail
    )

    measured = {n: t["real_time_factor"] for n, t in ticks.items() if "real_time_factor" in t}
    slowest = min(measured, key=measured.get) if measured else None
    detail = f"slowest: {slowest}"
    ceiling = ticks.get(slowest, {}).get("plant_real_time_factor")
    if ceiling is not None:
        detail += f" (its dynamic plant alone runs at {ceiling:.1f}× real time)"
    targets["real_time_factor_min"] = _target(
        measured.get(slowest), REAL_TIME_FACTOR_MIN, "≥", detail
    )

    growth = _Growth(results, "exact")
    polyhedral = _Growth(results, "polyhedral")
    targets["exact_growth_8_to_256"] = _target(
        growth,
        EXACT_GROWTH_LIMIT,
        "≤",
        "exact Clarabel median at 256 over at 8: one 4-row cone for any facet count, so 1 by "
        "construction (the polyhedral ball's own growth: "
        + ("-" if polyhedral is None else f"{polyhedral:.2f}")
        + ")",
    )

    peers = results.get("peers", {})
    mink = peers.get("mink_inscribed")
    ours = results.get("ours", {})
    held = ours.get("max_violation") is not None and ours["max_violation"] <= EXACT_VIOLATION_LIMIT
    tangent = peers.get("mink")
    ratio = _target(
        mink["ratio"] if mink else None,
        MINK_RATIO_LIMIT,
        "≤",
        "ours with the exact ball over mink with the polyhedron inscribed in it; beyond ε: ours "
        f"{_um(ours.get('max_violation'))} µm, mink {_um(mink['max_violation']) if mink else '-'}"
        " µm; like for like, both on the tangent polyhedron: "
        + ("-" if tangent is None else f"{tangent['ratio']:.2f}"),
    )
    if ratio["met"] is not None:
        ratio["met"] = ratio["met"] and held
    targets["mink_ratio"] = ratio
    return targets


def _Growth(results: dict, representation: str) -> float | None:
    """The Clarabel median at 256 constraints over that at 8, for ``representation``."""
    medians = {
        row["constraints"]: row["median_us"]
        for row in results.get("solve_table", [])
        if row["representation"] == representation and row["solver"] == "clarabel"
    }
    return medians[256] / medians[8] if 8 in medians and 256 in medians else None


def FormatReport(results: dict) -> str:
    """The whole printed report: parts (a), (b), (c), the targets and the machine."""
    parts = [
        _FormatSolveTable(results["solve_table"]),
        _FormatTicks(results["ticks"]),
        _FormatLcmLoop(results.get("lcm_loop", {})),
        _FormatPeers(results),
        _FormatTargets(results["targets"]),
        _FormatMachine(results["machine"], results.get("quick", False)),
    ]
    return "\n\n".join(parts)


def _FormatSolveTable(table: list) -> str:
    columns = []
    for row in table:
        key = (row["representation"], row["solver"])
        if key not in columns:
            columns.append(key)
    counts = sorted({row["constraints"] for row in table})
    cell = {(r["constraints"], r["representation"], r["solver"]): r for r in table}
    labels = [f"{_REPRESENTATION_LABELS.get(r, r)}:{s}" for r, s in columns]
    width = max(9, *(len(x) for x in labels)) + 1

    def block(title, field):
        header = f"{'constraints':>11}  {'Pentium IV':>10}" + "".join(
            f"{x:>{width}}" for x in labels
        )
        lines = [title, header, "-" * len(header)]
        for k in counts:
            paper = next((r["paper_ms"] for r in table if r["constraints"] == k), None)
            text = f"{k:>11d}  {(f'{paper:g} ms' if paper else '-'):>10}"
            for rep, solver in columns:
                r = cell.get((k, rep, solver))
                text += f"{_fmt(r[field] if r else None):>{width}}"
            lines.append(text)
        return lines

    lines = block(
        "(a) The paper's timing table: 7 decision variables (Steady Hand), a VF1 ball of k "
        "constraint rows.\n    FixtureProgram.Solve (update + solve + checks), median µs:",
        "median_us",
    )
    lines += [""] + block("    the same, p99 µs:", "p99_us")
    lines += [""] + block("    the solver call alone, median µs:", "solver_median_us")
    lines.append("")
    lines.append(
        "    poly = k facets spread over the sphere; n×m = the paper's sphere (eq. 22.8) with k "
        "distinct facets;"
    )
    lines.append(
        "    exact = the Lorentz cone (4 rows), the same bound at every k. Largest step outside "
        "the true ball (% of ε):"
    )
    for rep in ("polyhedral", "paper_sphere", "exact"):
        worst = {
            k: max(
                (
                    r["max_violation_ratio"]
                    for r in table
                    if r["constraints"] == k and r["representation"] == rep
                ),
                default=None,
            )
            for k in counts
        }
        if any(v is not None for v in worst.values()):
            text = "  ".join(f"k={k}: {100 * v:.2g}%" for k, v in worst.items() if v is not None)
            lines.append(f"      {_REPRESENTATION_LABELS[rep]:<5} {text}")
    for k in counts:
        paper = next((r["paper_ms"] for r in table if r["constraints"] == k), None)
        ours = cell.get((k, "exact", "clarabel"))
        if paper and ours and ours["median_us"]:
            lines.append(
                f"    {k} constraints: paper {paper:g} ms; ours (exact, Clarabel) "
                f"{ours['median_us']:.0f} µs = {paper * 1e3 / ours['median_us']:.0f}× faster"
            )
    return "\n".join(lines)


def _FormatTicks(ticks: dict) -> str:
    header = (
        f"{'scenario':<28} {'plant':<9} {'ticks':>6} {'median µs':>10} {'p99 µs':>9} "
        f"{'solve µs':>9} {'b2b µs':>7} {'RTF':>6} {'ctrl':>5} {'plant µs':>9} {'RTF max':>8}"
        "  heaviest phase (median µs)"
    )
    lines = [
        "(b) The full controller tick (kinematics, rows, update, solve, safety) at 1 kHz, "
        "RTF = simulated / wall time,\n    ctrl = share of the wall time in controller ticks, "
        "b2b = the logged ticks replayed back to back (warm caches),\n    plant µs = one "
        "simulated ms of the dynamic plant alone, driven by the logged command, and RTF max the "
        "real-time factor it allows:",
        header,
        "-" * len(header),
    ]
    for name, t in ticks.items():
        if "error" in t:
            lines.append(f"{name:<28} skipped: {t['error']}")
            continue
        phases = {p: s for p, s in t["phases"].items() if s["ticks"] >= MIN_PHASE_TICKS}
        heavy = max(phases, key=lambda p: phases[p]["median_us"]) if phases else None
        heavy_text = f"{heavy} ({phases[heavy]['median_us']:.0f})" if heavy else "-"
        if len(t["phases"]) > 1:
            heavy_text += f", {len(t['phases'])} phases"
        lines.append(
            f"{name:<28} {t['plant_mode']:<9} {t['ticks']:>6d} {_fmt(t['median_us']):>10} "
            f"{_fmt(t['p99_us']):>9} {_fmt(t['solve_median_us']):>9} "
            f"{_fmt(t.get('back_to_back_median_us')):>7} {t['real_time_factor']:>6.2f} "
            f"{100 * t['controller_share']:>4.0f}% {_fmt(t.get('plant_step_us')):>9} "
            f"{_fmt(t.get('plant_real_time_factor')):>8}  {heavy_text}"
        )
    mixed = {name: t for name, t in ticks.items() if "mixed_tick_us" in t}
    if mixed:
        lines.append(
            "  each logged tick replayed with one step of the plant alone after it (the two "
            "evict each other's caches), medians,\n  alone → mixed:"
        )
    for name, t in mixed.items():
        lines.append(
            f"  {name:<28} tick {_fmt(t['back_to_back_median_us']):>4} → "
            f"{_fmt(t['mixed_tick_us']):>4} µs, plant ms {_fmt(t['plant_step_us']):>4} → "
            f"{_fmt(t['mixed_plant_step_us']):>4} µs"
        )
    return "\n".join(lines)


def _FormatLcmLoop(loops: dict) -> str:
    lines = [
        "(b) over LCM: the same tick with the robot in another process (vf-drake robot-driver, "
        "the dynamic plant),\n    UDP multicast between them, both at real time; holds = "
        "ticks held (a stale state, say);\n    the controller waits for each tick spinning or "
        "sleeping (plant.pacing):"
    ]
    for name, pacings in loops.items():
        for pacing, r in pacings.items():
            label = f"{name} ({pacing})"
            if "error" in r:
                lines.append(f"  {label:<26} skipped: {r['error']}")
                continue
            values = ", ".join(f"{k} {v:.3g}" for k, v in r["values"].items())
            lines.append(
                f"  {label:<26} median {_fmt(r['median_us'])} µs (of the ticks that moved "
                f"{_fmt(r.get('moving_median_us'))}), p99 {_fmt(r['p99_us'])} µs "
                f"over {r['ticks']} ticks; holds {r['holds']}; commands sent {r['published']}, "
                f"withheld {r['withheld']}" + (f"; {values}" if values else "")
            )
    if not loops:
        lines.append("  (none measured)")
    return "\n".join(lines)


def _FormatPeers(results: dict) -> str:
    problem = results["peer_problem"]
    rows = [(name, results[name]) for name in OURS if name in results]
    rows += list(results["peers"].items())
    labels = []
    for name, r in rows:
        label = _PEER_LABELS.get(name, name)
        if "solver_call_share" in r:
            label += f" (Clarabel on {100 * r['solver_call_share']:.0f} % of ticks)"
        labels.append(label)
    width = max(50, *(len(label) for label in labels))
    header = (
        f"{'method':<{width}} {'median µs':>10} {'p99 µs':>9} {'ours/peer':>14} "
        f"{'beyond ε µm':>12} {'% of ε':>7}"
    )
    lines = [
        f"(c) Peers on the equivalent problem: the tool tip pushed out of a "
        f"{problem['tolerance_m'] * 1e3:g} mm ball at {problem['push_speed_m_per_s'] * 1e3:g} "
        f"mm/s, {len(problem['directions'])} directions × {problem['ticks_per_direction']} "
        f"ticks; polyhedral balls have {problem['facets']} facets, tangent to the sphere (its "
        "vertices outside it) or inscribed; each peer's ratio is against ours on its problem "
        "(free: no ball; poly: the same tangent polyhedron; exact: the ball held exactly):",
        header,
        "-" * len(header),
    ]
    for label, (_, r) in zip(labels, rows):
        ratio = f"{r['ratio']:.2f} ({_SHORT[r['compared_with']]})" if "ratio" in r else ""
        lines.append(
            f"{label:<{width}} {_fmt(r['median_us']):>10} "
            f"{_fmt(r['p99_us']):>9} {ratio:>14} {_um(r['max_violation']):>12} "
            f"{100 * r['max_violation_ratio']:>6.1f}%"
        )
    for name, reason in results.get("peers_skipped", {}).items():
        lines.append(f"{_PEER_LABELS.get(name, name):<{width}} skipped: {reason}")
    return "\n".join(lines)


def _FormatTargets(targets: dict) -> str:
    lines = ["Targets (issue 8):"]
    for name, t in targets.items():
        verdict = {True: "met", False: "NOT met", None: "not measured"}[t["met"]]
        lines.append(
            f"  {name:<38} {_fmt(t['value']):>9} {t['relation']} {t['limit']:g}  "
            f"[{verdict}]  {t['detail']}"
        )
    return "\n".join(lines)


def _FormatMachine(machine: dict, quick: bool) -> str:
    threads = ", ".join(f"{k}={v}" for k, v in machine["threads_env"].items() if v is not None)
    return (
        f"Machine: {machine['cpu']}, {machine['cores']} cores, Python {machine['python']}, "
        f"drake {machine['drake']}, numpy {machine['numpy']}; threads: {threads or 'unset'}; "
        f"load average {machine['load_average_start']} → {machine['load_average_end']}"
        + ("; QUICK run (few repetitions)" if quick else "")
    )


def _target(value, limit, relation, detail) -> dict:
    if value is None or not math.isfinite(value):
        met = None
    else:
        met = value <= limit if relation == "≤" else value >= limit
    return {"value": value, "limit": limit, "relation": relation, "met": met, "detail": detail}


def _fmt(x) -> str:
    if x is None:
        return "-"
    return f"{x:.0f}" if abs(x) >= 10 else f"{x:.3g}"


def _um(x) -> str:
    return "-" if x is None else f"{x * 1e6:.3f}"
