"""Fault containment, the independent verifier and reproducibility.

* An exception inside ``solve`` (here: in a user's robot subclass) becomes a
  logged CRASH status, and an ``ompl.tools.Benchmark`` goes on with its next
  runs.
* The planner stops steering once its termination condition fires.
* :func:`cbf_ompl.app.verify.verify_path` catches unsafe states, segments and
  out-of-bounds inputs of control paths.
* The same seed gives bit-identical paths and tree sizes; the ``plan`` JSON
  record carries the seed and the package versions.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ompl import base as ob
from ompl import control as oc
from ompl import tools as ot
from ompl import util as ou

from cbf_ompl.app import cli
from cbf_ompl.app.plan import PACKAGES, plan_once
from cbf_ompl.planning.planner import CBFRRTstar
from cbf_ompl.app.planners import build
from cbf_ompl.robots import SingleIntegrator, make_robot
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.ompl_edge.setups import make_control_setup, make_geometric_setup, seed_ompl
from cbf_ompl.app.verify import verify_path


class FaultyRobot(SingleIntegrator):
    """A user robot whose integration raises on chosen calls (counted over the robot's life)."""

    def __init__(self, fail_on_run: int | None = None, fail_after: int = 5) -> None:
        super().__init__()
        self.runs = 0
        self.calls = 0
        self.fail_on_run = fail_on_run
        self.fail_after = fail_after

    def _maybe_fail(self) -> None:
        self.calls += 1
        if (self.fail_on_run is None or self.runs == self.fail_on_run) and self.calls > self.fail_after:
            raise RuntimeError(f"user robot failure on run {self.runs}")

    def integrate(self, q: Any, w: Any, dt: Any) -> Any:
        self._maybe_fail()
        return super().integrate(q, w, dt)


def _iteration_ptc(planner: CBFRRTstar, n: int) -> Any:
    """Stop after ``n`` iterations (deterministic); a time guard keeps a broken planner from hanging the suite.

    Through ``max_iterations``: the native loop polls a termination condition
    only between its slices of iterations.
    """
    planner.set_param("max_iterations", n)
    return ob.timedPlannerTerminationCondition(30.0)


# --------------------------------------------------------------------------- fault containment


def test_user_robot_exception_in_solve_is_logged_crash(caplog: Any) -> None:
    scene = load_scene("empty")
    robot = FaultyRobot(fail_on_run=None, fail_after=3)
    ss = make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot)
    ss.setPlanner(planner)
    ss.setup()
    with caplog.at_level(logging.ERROR, logger="cbf_ompl"):
        status = ob.Planner.solve(planner, 5.0)
    assert status == ob.PlannerStatus.CRASH
    assert int(status) == 7
    failed = [r for r in caplog.records if "solve failed" in r.getMessage()]
    assert len(failed) == 1
    # The reason is logged with the record (the exception and its traceback).
    assert failed[0].exc_info is not None
    assert "user robot failure" in str(failed[0].exc_info[1])
    # The planner is still usable after the crash: clear() and solve again.
    robot.fail_after = 10**9
    ss.clear()
    assert ob.Planner.solve(planner, _iteration_ptc(planner, 5)) != ob.PlannerStatus.CRASH
    assert planner.vertices >= 1


def test_benchmark_continues_after_a_crashing_run(tmp_path: Path) -> None:
    ou.setLogLevel(ou.LOG_ERROR)
    seed_ompl(11)
    scene = load_scene("empty")
    robot = FaultyRobot(fail_on_run=2, fail_after=0)
    ss = make_geometric_setup(scene, robot)
    bench = ot.Benchmark(ss, "faulty")
    bench.addPlannerAllocator(lambda si: CBFRRTstar(si, scene, robot, rewire=False))

    def pre(planner: Any) -> None:
        robot.runs += 1
        robot.calls = 0

    bench.setPreRunEvent(pre)
    req = ot.Request(
        maxTime=0.15,
        maxMem=4096.0,
        runCount=4,
        timeBetweenUpdates=0.05,
        displayProgress=False,
        saveConsoleOutput=False,
        simplify=False,
    )
    logging.getLogger("cbf_ompl").disabled = True  # the expected traceback stays out of the output
    try:
        bench.benchmark(req)
    finally:
        logging.getLogger("cbf_ompl").disabled = False
    exp = bench.getRecordedExperimentData()
    runs = [r.to_dict() for r in exp.planners[0].runs]
    assert len(runs) == 4  # every run recorded, none lost to the crash
    statuses = [int(float(r["status ENUM"])) for r in runs]
    assert statuses[1] == 7  # CRASH on the second run
    assert all(s != 7 for k, s in enumerate(statuses) if k != 1)
    assert robot.runs == 4
    log = tmp_path / "faulty.log"
    bench.saveResultsToFile(str(log))
    bench.setPreRunEvent(lambda planner: None)
    assert log.stat().st_size > 0


def test_steering_stops_when_termination_condition_fires() -> None:
    """Once ``ptc`` is true the planner must not keep integrating (counted in steps, not seconds)."""
    scene = load_scene("empty")
    overshoots = []
    for threshold in (20, 50, 90, 200):
        seed_ompl(1)
        robot = FaultyRobot(fail_on_run=None, fail_after=10**9)
        ss = make_geometric_setup(scene, robot)
        planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot)
        ss.setPlanner(planner)
        ss.setup()
        # True from the integration step at which the budget (in steps) is
        # spent: typically in the middle of a steering call.
        ptc = ob.PlannerTerminationCondition(lambda robot=robot, t=threshold: robot.calls >= t)
        status = ob.Planner.solve(planner, ptc)
        assert status != ob.PlannerStatus.CRASH
        assert robot.calls >= threshold
        overshoots.append(robot.calls - threshold)
    # One lockstep batch may finish its current step; the rest of a
    # steering horizon (tens to hundreds of steps) must not run.
    assert max(overshoots) <= 2, overshoots


# --------------------------------------------------------------------------- verifier


def test_verify_path_flags_states_segments_and_inputs() -> None:
    scene = load_scene("paper")
    robot = make_robot("single-integrator")
    ob0 = scene.obstacles[0]
    centre = np.asarray(ob0.center, dtype=float)
    r = float(max(ob0.semi_axes)) + scene.robot_radius
    # A segment across an obstacle whose end points are free.
    p0, p1 = centre - [r + 0.2, 0.0], centre + [r + 0.2, 0.0]
    assert scene.is_free(np.stack([p0, p1])).all()
    rep = verify_path(np.stack([p0, p1]), scene, robot)
    assert rep.unsafe_states == 0 and rep.unsafe_segments == 1 and not rep.safe
    rep = verify_path(np.stack([p0, centre]), scene, robot)
    assert rep.unsafe_states == 1
    # Inputs: one per segment; the second is over the bound.
    free = np.stack([p0, p0 + [0.0, 0.01], p0 + [0.0, 0.02]])
    w_ok = np.array([[0.0, robot.input_high[1]], [0.0, 0.5]])
    assert verify_path(free, scene, robot, w_ok).safe
    w_bad = np.array([[0.0, 0.5], [0.0, robot.input_high[1] * 1.01]])
    rep = verify_path(free, scene, robot, w_bad)
    assert rep.unsafe_inputs == 1 and rep.inputs == 2 and not rep.safe
    rep = verify_path(free, scene, robot, np.array([[np.nan, 0.0], [0.0, 0.0]]))
    assert rep.unsafe_inputs == 1


@pytest.mark.parametrize("robot_name", ["unicycle", "double-integrator"])
def test_control_path_of_our_planner_respects_input_bounds(robot_name: str) -> None:
    scene = load_scene("clutter")
    robot = make_robot(robot_name)
    seed_ompl(4)
    ss = make_control_setup(scene, robot, cbf=True)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot)
    ss.setPlanner(planner)
    ss.setup()
    ob.Planner.solve(planner, _iteration_ptc(planner, 40))
    assert planner.vertices > 1
    assert ss.haveSolutionPath()
    path = oc.PathControl(ss.getSolutionPath())
    m = len(robot.input_low)
    states = np.array([robot.state_from_ompl(path.getState(i)) for i in range(path.getStateCount())])
    controls = np.array([[path.getControl(i)[k] for k in range(m)] for i in range(path.getControlCount())])
    assert len(controls) == len(states) - 1 > 0
    rep = verify_path(states, scene, robot, controls)
    assert rep.inputs == len(controls)
    assert rep.safe, rep


# --------------------------------------------------------------------------- reproducibility


def _seeded_run(seed: int, planner_name: str, scene_name: str, robot_name: str, iterations: int) -> tuple[Any, ...]:
    scene = load_scene(scene_name)
    robot = make_robot(robot_name)
    ss, planner = build(planner_name, scene, robot, seed=seed)
    ss.setup()
    ob.Planner.solve(planner, _iteration_ptc(planner, iterations))
    states = planner.solution_states()
    return (
        planner.vertices,
        planner.tree_states().copy(),
        None if states is None else np.asarray(states).copy(),
        planner.best_cost,
    )


@pytest.mark.parametrize(
    ("planner_name", "scene_name", "robot_name"),
    [
        ("cbf-rrtstar", "clutter", "unicycle"),
        ("adaptive-cbf-rrtstar", "narrow", "single-integrator"),
        ("cbf-rrtstar-control", "double_integrator", "double-integrator"),
    ],
)
def test_same_seed_gives_identical_paths_and_trees(planner_name: str, scene_name: str, robot_name: str) -> None:
    a = _seeded_run(17, planner_name, scene_name, robot_name, 30)
    b = _seeded_run(17, planner_name, scene_name, robot_name, 30)
    c = _seeded_run(18, planner_name, scene_name, robot_name, 30)
    assert a[0] == b[0] > 1
    assert np.array_equal(a[1], b[1])  # bit-identical trees
    assert (a[2] is None) == (b[2] is None)
    if a[2] is not None:
        assert np.array_equal(a[2], b[2])  # bit-identical paths
    assert a[3] == b[3] or (np.isnan(a[3]) and np.isnan(b[3]))
    # A different seed gives a different tree (the seed is really used).
    assert a[1].shape != c[1].shape or not np.array_equal(a[1], c[1])


def test_plan_json_records_seed_and_versions(tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / "run.json"
    argv = ["-q", "plan", "empty", "--robot", "single-integrator", "--planner", "rrt", "--time", "0.05"]
    assert cli.main([*argv, "--seed", "42", "--json", str(out)]) == 0
    capsys.readouterr()
    rec = json.loads(out.read_text(encoding="utf-8"))
    assert rec["seed"] == 42
    assert set(rec["versions"]) == set(PACKAGES)
    from importlib.metadata import version

    assert rec["versions"]["ompl"] == version("ompl")
    assert rec["versions"]["numpy"] == np.__version__
    assert rec["versions"]["cbf-ompl"] == version("cbf-ompl")
    # The API record has them too.
    api = plan_once(load_scene("empty"), make_robot("single-integrator"), "rrt", 0.05, seed=7, with_tree=False)
    assert api.record["seed"] == 7 and api.record["versions"] == rec["versions"]


def test_bench_records_seed_and_versions_and_keeps_run_logs(tmp_path: Path) -> None:
    import sqlite3

    from cbf_ompl.app import bench_database, benchmark

    runs = 3
    summary = benchmark.run_benchmark(
        ["empty"],
        "single-integrator",
        ["cbf-rrt"],
        runs,
        0.05,
        tmp_path,
        seed=3,
        plots=False,
        progress_bar=False,
    )
    # One log per run, each written when its run finished.
    assert len(summary["logs"]) == runs
    assert summary["runs"] == {"geometric_CBFRRT": runs}
    assert summary["crashed"] == [] and summary["not_run"] == 0
    assert summary["outcome"] == f"bench finished: {runs} of {runs} runs finished; database {tmp_path / 'benchmark.db'}"
    con = sqlite3.connect(tmp_path / "benchmark.db")
    try:
        # Seeds and versions are in the setup text, not in experiment
        # parameters (Planner Arena takes those for problem parameters).
        rows = [r[0] for r in con.execute("SELECT setup FROM experiments")]
        settings = [r[0] for r in con.execute("SELECT settings FROM plannerConfigs")]
        seeds = sorted(r[0] for r in con.execute("SELECT run_seed FROM runs"))
    finally:
        con.close()
    assert len(rows) == runs and all(
        "shard seed = 3" in r and "ompl version = " in r and f"numpy version = {np.__version__}" in r for r in rows
    )
    assert all("seed INTEGER = 3" in s and "ompl version" in s for s in settings)
    assert seeds == [3, 4, 5]  # run j of the group seeded 3 has seed 3 + j
    # The database can be rebuilt from the logs alone (what an interrupted run leaves).
    (tmp_path / "benchmark.db").unlink()
    db = bench_database.merge_existing_logs(tmp_path)
    assert db is not None
    con = sqlite3.connect(db)
    try:
        assert con.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == runs
    finally:
        con.close()


def test_crash_log_is_read_as_a_crashed_run(tmp_path: Path) -> None:
    """A run whose worker died is a one-run log that OMPL's reader takes, with status CRASH (7)."""
    import signal
    import sqlite3

    from cbf_ompl.app.bench_database import merge_logs, write_crash_log
    from cbf_ompl.app.bench_workers import Crash
    from cbf_ompl.app.benchmark import make_tasks
    from cbf_ompl.app.plan import package_versions

    tasks = make_tasks(["empty"], "single-integrator", ["rrt", "control-rrt"], 2, 0.5, 5, tmp_path)
    versions = package_versions()
    logs = [
        write_crash_log(Crash(tasks[1], 0.25, signal=signal.SIGSEGV), versions),
        write_crash_log(Crash(tasks[3], 0.5, exit_code=3), versions),
    ]
    db = tmp_path / "crash.db"
    merge_logs(db, logs)
    con = sqlite3.connect(db)
    try:
        rows = con.execute(
            "SELECT p.name, r.status, r.solved, r.time, r.run_seed, r.crash_signal, r.crash_exit_code, e.setup "
            "FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid JOIN experiments e ON e.id = r.experimentid"
        ).fetchall()
        crash = con.execute("SELECT description FROM enums WHERE name = 'status' AND value = 7").fetchone()
        experiment_columns = {r[1] for r in con.execute("PRAGMA table_info(experiments)")}
    finally:
        con.close()
    assert crash == ("Crash",)
    assert sorted(r[:7] for r in rows) == [
        ("control_ControlRRT", 7, 0, 0.5, tasks[3].run_seed, None, 3),
        ("geometric_RRT", 7, 0, 0.25, tasks[1].run_seed, int(signal.SIGSEGV), None),
    ]
    # Like a finished run's log: seeds and versions in the setup text, no experiment parameters.
    seeds = {t.run_seed: t.seed for t in (tasks[1], tasks[3])}
    assert all(
        f"shard seed = {seeds[r[4]]}" in r[7] and f"run seed = {r[4]}" in r[7] and "ompl version = " in r[7]
        for r in rows
    )
    assert not any("shard" in c or c.endswith("_version") for c in experiment_columns)
