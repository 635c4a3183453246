"""End-to-end tests of ``cbf-ompl bench`` and ``cbf-ompl plot``: database, Planner Arena, shards, Dask."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from cbf_ompl.app import cli

PLANNERS = "rrtstar,cbf-rrtstar,control-rrt,cbf-rrtstar-control"
OUR_COLUMNS = {
    "best_cost",
    "first_solution_time",
    "first_solution_vertices",
    "graph_states",
    "iterations",
    "min_barrier",
    "qp_solves",
    "unsafe_inputs",
    "unsafe_states",
}



def _bench(out: Path, planners: str, runs: int, time: str = "0.3", *extra: str) -> int:
    argv = ["-q", "bench", "paper", "--robot", "unicycle", "--planners", planners, "--runs", str(runs)]
    return cli.main([*argv, "--time", time, "--out", str(out), *extra])


def _counts(db: Path) -> dict[str, int]:
    con = sqlite3.connect(db)
    try:
        rows = con.execute(
            "SELECT p.name, COUNT(*) FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid GROUP BY p.name"
        ).fetchall()
    finally:
        con.close()
    return dict(rows)


@pytest.fixture(scope="module")
def bench_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("bench")
    # 1 s runs: control runs need an exact path for the checks below, also on a loaded machine.
    assert _bench(out, PLANNERS, 2, "1.0") == 0
    return out


def test_bench_writes_one_database_with_all_planners(bench_dir: Path) -> None:
    db = bench_dir / "benchmark.db"
    assert _counts(db) == {
        "geometric_RRTstar": 2,
        "geometric_CBFRRTstar": 2,
        "control_ControlRRT": 2,
        "control_CBFRRTstarControl": 2,
    }
    # One log per run, named by experiment, run index and planner.
    logs = sorted(p.name for p in (bench_dir / "logs").glob("*.log"))
    assert len(logs) == 8
    assert logs[:2] == ["paper-unicycle-control-run0000-CBFRRTstarControl.log", "paper-unicycle-control-run0000-ControlRRT.log"]
    for fig in ("convergence.png", "success.png", "paths.png"):
        assert (bench_dir / fig).stat().st_size > 1000


def test_bench_database_tables_and_columns(bench_dir: Path) -> None:
    con = sqlite3.connect(bench_dir / "benchmark.db")
    try:
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type IN ('table', 'view')")}
        assert {"experiments", "plannerConfigs", "enums", "runs", "progress", "bestPlannerConfigs"} <= tables
        columns = {r[1] for r in con.execute("PRAGMA table_info(runs)")}
        assert OUR_COLUMNS | {"time", "solved", "status", "solution_length"} <= columns
        ours = con.execute(
            "SELECT r.graph_states, r.iterations, r.qp_solves FROM runs r JOIN plannerConfigs p "
            "ON p.id = r.plannerid WHERE p.name LIKE '%CBFRRTstar%'"
        ).fetchall()
        assert len(ours) == 4 and all(g >= 1 and it >= 1 and q >= 1 for g, it, q in ours)
        prog = con.execute(
            "SELECT p.name, COUNT(*) FROM progress g JOIN runs r ON r.id = g.runid "
            "JOIN plannerConfigs p ON p.id = r.plannerid GROUP BY p.name"
        ).fetchall()
        assert {name for name, n in prog if n > 0} >= {"geometric_CBFRRTstar", "control_CBFRRTstarControl"}
        pcols = {r[1] for r in con.execute("PRAGMA table_info(progress)")}
        assert {"time", "best_cost", "vertices", "iterations"} <= pcols
        # Stock RRT* keeps OMPL's own best cost.
        rrt = con.execute(
            "SELECT r.best_cost, r.solved FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid "
            "WHERE p.name = 'geometric_RRTstar'"
        ).fetchall()
        assert all(c is not None and c > 0 for c, solved in rrt if solved)
        # Control runs with a path carry an independent input-bound count (0:
        # every recorded input is inside the robot's box); geometric runs none.
        ctl = con.execute(
            "SELECT p.name, r.unsafe_inputs, r.unsafe_states FROM runs r JOIN plannerConfigs p "
            "ON p.id = r.plannerid WHERE p.name LIKE 'control_%' AND r.unsafe_states IS NOT NULL"
        ).fetchall()
        assert ctl and all(ui == 0 and us == 0 for _, ui, us in ctl)
        geo = con.execute(
            "SELECT r.unsafe_inputs FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid "
            "WHERE p.name LIKE 'geometric_%'"
        ).fetchall()
        assert all(ui is None for (ui,) in geo)
    finally:
        con.close()


def test_bench_database_loads_in_planner_arena(bench_dir: Path) -> None:
    database = pytest.importorskip("plannerarena.database", reason="plannerarena is not installed")
    data = database.load_database(str(bench_dir / "benchmark.db"))
    planners = set(data["planner_configs"]["planner"].cast(str).to_list())
    assert {"RRTstar", "CBFRRTstar", "ControlRRT", "CBFRRTstarControl"} <= planners
    assert "best cost" in data["attributes"]
    progress = data["progress"]
    assert progress.height > 0
    assert "best cost" in progress.columns
    ours = set(progress["planner"].cast(str).unique().to_list()) if "planner" in progress.columns else planners
    assert {"CBFRRTstar", "CBFRRTstarControl"} <= ours
    # Every page's queries and plots (one scene, --jobs 1; tests/test_arena.py has two scenes and shards).
    from arena_pages import arena_pages

    pages = arena_pages(bench_dir / "benchmark.db")
    assert set(pages) == {"paper-unicycle-geometric", "paper-unicycle-control"}
    assert all(rows["performance"] == 4 for rows in pages.values())


def test_plot_redraws_figures(bench_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["plot", str(bench_dir / "benchmark.db"), "--out", str(tmp_path)]) == 0
    written = capsys.readouterr().out.split()
    assert {Path(p).name for p in written} >= {"convergence.png", "success.png", "paths.png"}
    assert all(Path(p).stat().st_size > 1000 for p in written)


def test_jobs_two_gives_same_runs_as_jobs_one(tmp_path: Path) -> None:
    one, two = tmp_path / "one", tmp_path / "two"
    assert _bench(one, "rrt,control-rrt", 3, "0.2", "--jobs", "1", "--no-plots") == 0
    assert _bench(two, "rrt,control-rrt", 3, "0.2", "--jobs", "2", "--no-plots") == 0
    assert _counts(one / "benchmark.db") == _counts(two / "benchmark.db") == {
        "geometric_RRT": 3,
        "control_ControlRRT": 3,
    }
    assert len(list((two / "logs").glob("*.log"))) == 6  # one per run


def test_dask_local_cluster(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed", reason="dask[distributed] is not installed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        assert _bench(tmp_path, "rrt,control-rrt", 2, "0.2", "--jobs", "2", "--dask", cluster.scheduler_address,
                      "--no-plots") == 0
    assert _counts(tmp_path / "benchmark.db") == {"geometric_RRT": 2, "control_ControlRRT": 2}


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--planners", "rrt,nope", "--runs", "1", "--time", "0.1"], "unknown planner"),
        (["--planners", "rrt,rrt", "--runs", "1", "--time", "0.1"], "twice"),
        (["--planners", "rrt", "--runs", "0", "--time", "0.1"], "--runs"),
        (["--planners", "rrt", "--runs", "1", "--time", "0"], "--time"),
        (["--planners", "rrt", "--runs", "1", "--time", "0.1", "--jobs", "0"], "--jobs"),
    ],
)
def test_bench_bad_arguments(tmp_path: Path, extra: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["bench", "paper", "--robot", "unicycle", "--out", str(tmp_path), *extra]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


def test_bench_bad_scene_and_robot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = ["--planners", "rrt", "--runs", "1", "--time", "0.1", "--out", str(tmp_path)]
    assert cli.main(["bench", "paper", "missing.toml", "--robot", "unicycle", *base]) == 2
    assert cli.main(["bench", "paper", "--robot", "tank", *base]) == 2
    err = capsys.readouterr().err
    assert "scene" in err and "unknown robot" in err and "Traceback" not in err


def test_plot_bad_database(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "x.db"
    bad.write_text("not sqlite")
    assert cli.main(["plot", str(bad)]) == 2
    assert cli.main(["plot", str(tmp_path / "none.db")]) == 2
    assert "Traceback" not in capsys.readouterr().err


def test_run_seeds_are_paired_and_distinct(tmp_path: Path) -> None:
    """Run j of a scene and kind has one seed for every planner; different runs and groups differ."""
    from cbf_ompl.app.benchmark import make_tasks

    tasks = make_tasks(["paper", "empty"], "unicycle", ["cbf-rrt", "rrt", "cbf-rrtstar-control"], 5, 1.0, 7, tmp_path)
    assert len(tasks) == 2 * 3 * 5
    by_run: dict[tuple[str, str, int], set[int]] = {}
    for t in tasks:
        by_run.setdefault((t.scene, t.kind, t.run), set()).add(t.run_seed)
    assert all(len(seeds) == 1 for seeds in by_run.values())  # paired across planners
    assert len({next(iter(s)) for s in by_run.values()}) == 2 * 2 * 5
    # Run index first: an early end leaves every planner about as many runs.
    assert [t.run for t in tasks[:3]] == [0, 0, 1] and tasks[0].planner == "cbf-rrt"


def test_tasks_carry_each_planners_params_and_the_robots_and_pickle(tmp_path: Path) -> None:
    """Every task has its own planner's parameters (max_iterations for ours only) and the robot's, picklable."""
    import pickle

    from cbf_ompl.app.benchmark import _planner_params, make_tasks

    per_planner = _planner_params(["rrtstar", "cbf-rrtstar"], {"rrtstar": {"range": 1.2}, "cbf-rrtstar": {}}, 30)
    assert per_planner == {"rrtstar": {"range": 1.2}, "cbf-rrtstar": {"max_iterations": 30}}
    explicit = _planner_params(["cbf-rrtstar"], {"cbf-rrtstar": {"max_iterations": 5}}, 30)
    assert explicit == {"cbf-rrtstar": {"max_iterations": 5}}
    tasks = make_tasks(["empty"], "unicycle", ["rrtstar", "cbf-rrtstar"], 2, 0.5, 3, tmp_path, per_planner,
                       {"v_max": 0.8})
    assert {t.planner: t.planner_params for t in tasks} == {
        "rrtstar": (("range", 1.2),), "cbf-rrtstar": (("max_iterations", 30),)}
    assert {t.robot_params for t in tasks} == {(("v_max", 0.8),)}
    assert pickle.loads(pickle.dumps(tasks)) == tasks


def test_iteration_limited_runs_repeat_bit_for_bit_across_jobs(tmp_path: Path) -> None:
    """With --iterations our planners' runs are identical for --jobs 1 and --jobs 2."""
    import sqlite3

    from cbf_ompl.app.benchmark import run_benchmark

    def results(jobs: int) -> list[tuple[int, float]]:
        out = tmp_path / f"jobs{jobs}"
        run_benchmark(
            ["paper"],
            "single-integrator",
            ["cbf-rrtstar"],
            4,
            60.0,
            out,
            jobs=jobs,
            seed=3,
            plots=False,
            progress_bar=False,
            max_iterations=25,
        )
        con = sqlite3.connect(out / "benchmark.db")
        try:
            rows = con.execute("SELECT graph_states, solution_length FROM runs").fetchall()
        finally:
            con.close()
        return sorted((int(g), float(c) if c is not None else -1.0) for g, c in rows)

    one, two = results(1), results(2)
    assert len(one) == 4
    assert one == two
    # Different seeds per run: not four copies of one run.
    assert len(set(one)) > 1
