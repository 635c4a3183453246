"""A user-written, instrumented ``ompl.tools.Benchmark`` (not the CLI): issue 21's "done when", and hand-built setups.

Geometric: og.RRTstar, og.InformedRRTstar and CBF-RRT* on one setup;
control: oc.RRT and CBF-RRT* on the control setup (og planners cannot share
a control Benchmark: GUIDE §5). Every solved run must have
``correct_solution`` = 1 and every column filled.
"""

from __future__ import annotations

import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from ompl import base as ob
from ompl import control as oc
from ompl import geometric as og
from ompl import tools as ot
from ompl import util as ou

import cbf_ompl
from cbf_ompl.ompl_edge.setups import seed_ompl

# Columns every solved run of an instrumented Benchmark has (not NULL).
EVERY_PLANNER = ("correct_solution", "unsafe_states", "unsafe_segments", "min_barrier", "solution_clearance",
                 "solution_smoothness", "solution_total_turning", "solution_max_curvature", "solution_path_length",
                 "first_solution_time")
OURS = ("graph_states", "best_cost", "iterations", "qp_solves")


def _database(b: object, tmp_path: Path, name: str) -> list[dict]:
    log = tmp_path / f"{name}.log"
    b.saveResultsToFile(str(log))
    db = tmp_path / f"{name}.db"
    subprocess.run([sys.executable, "-m", "ompl.ompl_benchmark_statistics", str(log), "-d", str(db)], check=True,
                   capture_output=True)
    con = sqlite3.connect(db)
    con.row_factory = sqlite3.Row
    try:
        return [dict(r) for r in con.execute(
            "SELECT p.name AS planner, r.* FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid")]
    finally:
        con.close()


def _check_complete(rows: list[dict], ours: set[str], stock_exact: bool = True) -> None:
    """Every solved row has every column, and no unsafe state or segment.

    ``stock_exact=False``: the stock planners ran on the setup's own motion
    validator (a hand-built setup keeps OMPL's sampled DiscreteMotionValidator),
    whose segments may clip an obstacle between its samples; their unsafe
    columns are then measurements, not guarantees, and only ours must be 0.
    """
    assert rows
    for r in rows:
        if not r["solved"]:
            continue
        mine = r["planner"] in ours
        missing = [c for c in EVERY_PLANNER + (OURS if mine else ()) if r.get(c) is None]
        assert not missing, (r["planner"], missing)
        if mine or stock_exact:
            assert r["unsafe_states"] == 0 and r["unsafe_segments"] == 0, r["planner"]


def test_geometric_user_benchmark_is_correct_and_complete(tmp_path: Path) -> None:
    ou.setLogLevel(ou.LOG_WARN)
    scene, robot = cbf_ompl.load_scene("paper"), cbf_ompl.make_robot("unicycle")
    seed_ompl(3)
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    si = ss.getSpaceInformation()
    b = ot.Benchmark(ss, "user-geometric")
    b.addPlanner(og.RRTstar(si))
    b.addPlanner(og.InformedRRTstar(si))
    b.addPlannerAllocator(lambda si_: cbf_ompl.CBFRRTstar(si_, scene, robot))
    cbf_ompl.instrument_benchmark(b, ss)
    b.benchmark(ot.Request(0.5, 4096.0, 2, 0.05, False, False, True))
    rows = _database(b, tmp_path, "geometric")
    assert {r["planner"] for r in rows} == {"geometric_RRTstar", "geometric_InformedRRTstar", "geometric_CBFRRTstar"}
    assert any(r["solved"] for r in rows if r["planner"] == "geometric_CBFRRTstar")
    _check_complete(rows, {"geometric_CBFRRTstar"})
    for r in rows:
        if r["solved"]:
            assert r["correct_solution"] == 1, r["planner"]


def test_control_user_benchmark_is_complete_and_correct(tmp_path: Path) -> None:
    ou.setLogLevel(ou.LOG_WARN)
    scene, robot = cbf_ompl.load_scene("paper"), cbf_ompl.make_robot("unicycle")
    seed_ompl(3)
    cs = cbf_ompl.make_control_setup(scene, robot)
    si = cs.getSpaceInformation()
    b = ot.Benchmark(cs, "user-control")
    b.addPlanner(oc.RRT(si))
    b.addPlannerAllocator(lambda si_: cbf_ompl.CBFRRTstar(si_, scene, robot))
    cbf_ompl.instrument_benchmark(b, cs)
    b.benchmark(ot.Request(1.0, 4096.0, 2, 0.05, False, False, True))
    rows = _database(b, tmp_path, "control")
    assert {r["planner"] for r in rows} == {"control_RRT", "control_CBFRRTstar"}
    assert any(r["solved"] for r in rows if r["planner"] == "control_CBFRRTstar")
    _check_complete(rows, {"control_CBFRRTstar"})
    # Metres, not OMPL's control "solution length" (a duration in seconds).
    for r in rows:
        if r["solved"] and r["planner"] == "control_CBFRRTstar":
            assert r["solution_path_length"] == pytest.approx(r["best_cost"], rel=1e-6)
    # LEAD: this assertion needs the h2-control branch (control paths that OMPL's
    # path.check() accepts, issue 21 #3); on h3-bench alone it fails for
    # control_CBFRRTstar. Not xfailed on purpose: verify after merging.
    bad = [r["planner"] for r in rows if r["solved"] and r["correct_solution"] != 1]
    assert not bad, f"solved runs with correct_solution != 1: {bad}"


def _hand_built(scene: object) -> tuple[og.SimpleSetup, object]:
    """A single-integrator setup as an OMPL user writes it: no cbf_ompl setup builder."""
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
    bounds.setLow(0, x_lo), bounds.setHigh(0, x_hi), bounds.setLow(1, y_lo), bounds.setHigh(1, y_hi)
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    robot = cbf_ompl.make_robot("single-integrator")
    ss.setStateValidityChecker(scene.validity_checker(robot))
    si = ss.getSpaceInformation()
    start, goal = si.allocState(), si.allocState()
    start[0], start[1] = scene.start[0], scene.start[1]
    goal[0], goal[1] = scene.goal
    ss.setStartAndGoalStates(start, goal, scene.goal_radius)
    ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    return ss, robot


def test_instrument_benchmark_takes_a_hand_built_setup(tmp_path: Path) -> None:
    ou.setLogLevel(ou.LOG_WARN)
    scene = cbf_ompl.load_scene("paper")
    ss, robot = _hand_built(scene)
    si = ss.getSpaceInformation()
    b = ot.Benchmark(ss, "hand-built")
    b.addPlanner(og.RRTstar(si))
    b.addPlannerAllocator(lambda si_: cbf_ompl.CBFRRTstar(si_, scene, robot))
    cbf_ompl.instrument_benchmark(b, ss)  # raised ParameterError ("not built by ...setups") before
    b.benchmark(ot.Request(0.4, 4096.0, 1, 0.05, False, False, True))
    rows = _database(b, tmp_path, "hand")
    _check_complete(rows, {"geometric_CBFRRTstar"}, stock_exact=False)
    assert all(r["solved"] for r in rows)


def test_a_hand_built_setup_with_stock_planners_only_is_recorded_without_error(tmp_path: Path) -> None:
    ou.setLogLevel(ou.LOG_WARN)
    ss, _ = _hand_built(cbf_ompl.load_scene("paper"))
    b = ot.Benchmark(ss, "stock-only")
    b.addPlanner(og.RRTstar(ss.getSpaceInformation()))
    cbf_ompl.instrument_benchmark(b, ss)
    b.benchmark(ot.Request(0.3, 4096.0, 1, 0.05, False, False, True))
    (row,) = _database(b, tmp_path, "stock")
    # No scene known: OMPL's columns are there, ours are NULL (never an error).
    assert row["solved"] == 1 and row["unsafe_states"] is None and row["first_solution_time"] is not None


def test_the_wheel_gives_a_python_planner_no_progress_properties_params_or_planner_data() -> None:
    # Why a plain Benchmark cannot record our planners fully (docs/benchmarks-plain.md).
    assert not hasattr(ob.Planner, "addPlannerProgressProperty")
    assert not hasattr(ob.Planner, "declareParam")
    scene, robot = cbf_ompl.load_scene("paper"), cbf_ompl.make_robot("single-integrator")
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    planner = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot)
    # The wheel's own ob.Planner.params() has no ParamSet binding; CBFRRTstar.params()
    # is ours (planning/parameter_base.py), which OMPL's C++ Benchmark never calls.
    for method in (planner.getPlannerProgressProperties, lambda: ob.Planner.params(planner)):
        with pytest.raises(TypeError, match="Unable to convert function return value"):
            method()
    assert planner.params().getParam("range") == str(planner.get_param("range"))
