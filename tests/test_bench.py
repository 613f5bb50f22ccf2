"""``vf-drake bench --quick`` runs every part and writes its JSON; no timing is asserted.

The machines running the tests are noisy, so no test compares a time with a number: they
check the layout, that times were measured (positive, p99 ≥ median), that the ratio is what it
says, and the violations — which do not depend on the machine.
"""

import contextlib
import io
import json
import math

import pytest

from vf_drake.bench.lcm_loop import LCM_LOOP_SCENARIOS
from vf_drake.bench.peers import PEER_FACETS
from vf_drake.bench.setup import BALL_TOLERANCE
from vf_drake.bench.solve import CONSTRAINT_COUNTS, PAPER_MS, PAPER_SPHERES, SOLVERS
from vf_drake.bench.ticks import _Mixed, _PlantAlone
from vf_drake.cli import DIAGRAMS_DIR, main
from vf_drake.pacing import PACINGS
from vf_drake.polyhedra import circumradius, sphere_facets, spread_sphere_facets
from vf_drake.scenario import LoadScenario
from vf_drake.simulation import RunScenario


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    """Runs ``vf-drake bench --quick --json FILE`` once; returns (exit code, JSON, stdout)."""
    path = tmp_path_factory.mktemp("bench") / "bench.json"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["bench", "--quick", "--json", str(path)])
    return code, json.loads(path.read_text()), out.getvalue()


def _timed(entry):
    assert entry["median_us"] > 0
    assert entry["p99_us"] >= entry["median_us"]


def test_exits_zero_with_the_layout(bench):
    code, results, _ = bench
    assert code == 0
    assert {"solve_table", "ticks", "peers", "machine"} <= set(results)
    assert isinstance(results["solve_table"], list)
    assert all(isinstance(results[k], dict) for k in ("ticks", "peers", "machine"))
    assert results["quick"] is True


def test_solve_table_covers_every_count_representation_and_solver(bench):
    table = bench[1]["solve_table"]
    seen = {(r["constraints"], r["representation"], r["solver"]) for r in table}
    expected = set()
    for k in CONSTRAINT_COUNTS:
        expected |= {(k, "polyhedral", s) for s in SOLVERS["polyhedral"]}
        expected |= {(k, "exact", s) for s in SOLVERS["exact"]}
        if k in PAPER_SPHERES:
            expected |= {(k, "paper_sphere", s) for s in SOLVERS["paper_sphere"]}
    assert seen == expected
    assert not any(r["solver"] == "osqp" and r["representation"] == "exact" for r in table)
    for r in table:
        assert {"constraints", "representation", "solver", "median_us", "p99_us"} <= set(r)
        assert isinstance(r["constraints"], int) and isinstance(r["solver"], str)
        _timed(r)
        assert 0 < r["solver_median_us"] <= r["median_us"]
        assert r["paper_ms"] == PAPER_MS.get(r["constraints"])
        assert r["repetitions"] >= 20
        assert r["ok_fraction"] == 1.0


def test_solve_table_row_counts_and_violations(bench):
    for r in bench[1]["solve_table"]:
        if r["representation"] == "exact":
            assert r["program_rows"] == 4  # a 3-D Lorentz cone, whatever k it stands in for
            assert r["facets"] is None
            assert r["max_violation"] <= 1e-9
        else:
            assert r["program_rows"] == r["facets"] == r["constraints"]
            # The step stays in the polyhedron, which reaches circumradius·ε.
            assert 0 <= r["max_violation_ratio"] <= r["circumradius"] - 1 + 1e-6


def test_paper_spheres_have_the_counts_they_stand_for():
    for k, (n, m) in PAPER_SPHERES.items():
        assert len(sphere_facets(n, m)) == k


def test_ticks_cover_every_scenario(bench):
    ticks = bench[1]["ticks"]
    assert set(ticks) == {p.stem for p in DIAGRAMS_DIR.glob("*.yaml")}
    for name, t in ticks.items():
        assert "error" not in t, f"{name}: {t.get('error')}"
        assert {"median_us", "p99_us", "real_time_factor"} <= set(t)
        _timed(t)
        assert t["real_time_factor"] > 0 and 0 < t["controller_share"] <= 1
        assert t["ticks"] > 0 and t["simulated_s"] == pytest.approx(0.2)
        assert t["phases"] and sum(p["ticks"] for p in t["phases"].values()) == t["ticks"]
        assert (
            t["back_to_back_median_us"] > 0
            and 0.0 <= t["solver_call_share"] <= t["bound_active_share"] <= 1.0
        )
        # Every shipped scenario simulates the dynamic plant: its own step is measured too.
        assert t["plant_mode"] == "dynamic"
        assert t["plant_step_us"] > 0 and t["plant_real_time_factor"] > 0
        assert t["plant_step_us"] * t["plant_real_time_factor"] == pytest.approx(1e3)
        # And the two replayed together, one plant step after each tick.
        assert t["mixed_tick_us"] > 0 and t["mixed_plant_step_us"] > 0
    assert "alone → mixed" in bench[2]


def test_the_tick_over_lcm_is_measured_against_a_driver_in_another_process(bench):
    loops = bench[1]["lcm_loop"]
    assert set(loops) == set(LCM_LOOP_SCENARIOS)
    for name, pacings in loops.items():
        assert tuple(pacings) == PACINGS  # each scenario once spinning, once sleeping
        for pacing, r in pacings.items():
            assert "error" not in r, f"{name} ({pacing}): {r.get('error')}"
            _timed(r)
            assert 0 < r["ticks"] <= r["ticks_run"] and r["simulated_s"] == pytest.approx(0.3)
            # One command a period, sent or withheld (a loaded machine may hold every tick).
            assert r["published"] + r["withheld"] >= r["ticks_run"] - 1
            assert 0 <= r["holds"] <= r["ticks_run"]
            # The ticks that moved, apart from the held ones (cheaper: no step).
            moved = r["moving_median_us"]
            assert moved is None or moved > 0  # None: a loaded machine held every timed tick
            if r["holds"] == 0:
                assert moved == r["median_us"]
            assert r["values"]["cone_revolutions"] >= 0
    assert "(b) over LCM" in bench[2] and "virtual_rcm (sleep)" in bench[2]


def test_a_kinematic_robot_has_no_plant_step_to_time():
    scenario = LoadScenario(DIAGRAMS_DIR / "virtual_rcm.yaml", duration=0.05)
    scenario.plant.mode = "kinematic"
    run = RunScenario(scenario, trials=1, progress=False)
    keep = run.logs[0].status[:, 2] > 0
    assert _PlantAlone(scenario, run.logs[0]) == {} and _Mixed(run, scenario, keep) == {}
    scenario.plant.mode = "dynamic"  # the same log drives the dynamic plant
    assert _PlantAlone(scenario, run.logs[0])["plant_step_us"] > 0
    mixed = _Mixed(run, scenario, keep)
    assert mixed["mixed_tick_us"] > 0 and mixed["mixed_plant_step_us"] > 0


def test_peers_ratio_and_violation(bench):
    results = bench[1]
    ours, peers = results["ours"], results["peers"]
    _timed(ours)
    assert ours["max_violation"] <= 1e-6
    assert ours["holds"] == 0
    assert 0.0 <= ours["solver_call_share"] <= 1.0
    assert "drake_diffik" in peers
    # Each peer is compared with ours on its own problem: DiffIK's has no ball; mink's is the
    # same tangent polyhedron as ours_polyhedral's (the ratio had been against our exact ball),
    # or, inscribed in the ball, ours with the ball held exactly.
    assert peers["drake_diffik"]["compared_with"] == "ours_free"
    if "mink" in peers:
        assert peers["mink"]["compared_with"] == "ours_polyhedral"
        assert peers["mink_inscribed"]["compared_with"] == "ours"
    for peer in peers.values():
        assert {"median_us", "ratio", "max_violation"} <= set(peer)
        _timed(peer)
        same = results[peer["compared_with"]]
        assert peer["ratio"] == pytest.approx(same["median_us"] / peer["median_us"], rel=1e-12)
    # DiffIK has no fixture: pushed 40 ticks × 10 µm, the tip leaves the 0.1 mm ball — and so
    # does ours without one, to the same place: the same problem, solved alike.
    free = results["ours_free"]
    _timed(free)
    assert peers["drake_diffik"]["max_violation"] > BALL_TOLERANCE
    assert free["max_violation"] == pytest.approx(peers["drake_diffik"]["max_violation"], rel=1e-3)
    assert free["holds"] == 0 and free["solver_call_share"] == 0.0
    # Our polyhedral ball, pushed at its farthest vertex, lets the tip reach that vertex.
    reach = circumradius(spread_sphere_facets(PEER_FACETS)) - 1
    assert results["ours_polyhedral"]["max_violation_ratio"] == pytest.approx(reach, abs=1e-3)


def test_mink_peer_holds_the_same_polyhedron(bench):
    pytest.importorskip("mink")
    peers = bench[1]["peers"]
    mink = peers["mink"]
    reach = circumradius(spread_sphere_facets(PEER_FACETS)) - 1
    # It settles at the polyhedron's vertex, outside ε, up to daqp's tolerance: the tangent
    # polyhedron's reach, as ours_polyhedral's.
    assert mink["max_violation_ratio"] == pytest.approx(reach, abs=0.02)
    assert mink["holds"] == 0
    # Inscribed, its vertices on the sphere: within about 1 % of ε (its linearisation).
    inscribed = peers["mink_inscribed"]
    assert inscribed["max_violation_ratio"] < 0.02
    assert inscribed["holds"] == 0


def test_machine_and_targets(bench):
    results = bench[1]
    machine = results["machine"]
    assert machine["cpu"] and machine["cores"] >= 1
    assert machine["drake"] == "1.51.1"
    assert {"python", "numpy", "threads_env"} <= set(machine)
    assert "OMP_NUM_THREADS" in machine["threads_env"]
    targets = results["targets"]
    assert set(targets) == {
        "virtual_rcm_tick_median_us",
        "suturing_heaviest_substep_median_us",
        "real_time_factor_min",
        "exact_growth_8_to_256",
        "mink_ratio",
    }
    rcm = targets["virtual_rcm_tick_median_us"]
    assert rcm["value"] == results["ticks"]["virtual_rcm"]["median_us"]
    assert rcm["met"] == (rcm["value"] <= 100.0)
    worst = min(t["real_time_factor"] for t in results["ticks"].values())
    assert math.isclose(targets["real_time_factor_min"]["value"], worst)
    # The mink target: ours holding the ball exactly, against mink holding it as it can.
    if "mink_inscribed" in results["peers"]:
        ratio = targets["mink_ratio"]
        assert ratio["value"] == results["peers"]["mink_inscribed"]["ratio"]
        assert "like for like, both on the tangent polyhedron: " in ratio["detail"]


def test_prints_the_table_like_the_paper(bench):
    out = bench[2]
    assert "Pentium IV" in out
    for k, ms in PAPER_MS.items():
        assert f"{k:>11d}  {f'{ms:g} ms':>10}" in out
    assert "(b) The full controller tick" in out and "virtual_rcm" in out
    assert "mink solve_ik" in out or "skipped" in out


def test_peers_skip_mink_with_a_message_when_it_is_absent(monkeypatch):
    import sys

    from vf_drake.bench.peers import MeasurePeers
    from vf_drake.bench.setup import LoadBenchRobot

    monkeypatch.setitem(sys.modules, "vf_drake.bench.mink", None)  # import raises ImportError
    lines = []
    out = MeasurePeers(
        LoadBenchRobot(), ticks=3, num_vertices=1, num_spread=0, warmup=1, progress=lines.append
    )
    assert "mink" not in out["peers"] and "drake_diffik" in out["peers"]
    assert out["skipped"]["mink"].startswith("mink is not installed")
    assert sum("skipping mink" in line for line in lines) == 1
