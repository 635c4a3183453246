"""``cbf_ompl.instrument_benchmark`` on a user's own ``ompl.tools.Benchmark``, end to end.

Log -> ``ompl_benchmark_statistics`` (OMPL's log reader, as ``bench`` uses it)
-> Planner Arena's loader and pages.
"""

from __future__ import annotations

import logging
import sqlite3
import sys
from pathlib import Path
from unittest import mock

import pytest
from ompl import geometric as og
from ompl import ompl_benchmark_statistics
from ompl import tools as ot

import cbf_ompl
from cbf_ompl.ompl_edge.setups import seed_ompl

ITERATIONS = 150


def _user_benchmark(tmp_path: Path, simplify: str = "dynamics") -> tuple[Path, object]:
    scene = cbf_ompl.load_scene("paper")
    robot = cbf_ompl.make_robot("unicycle")
    seed_ompl(1)
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    si = ss.getSpaceInformation()
    b = ot.Benchmark(ss, "user-experiment")
    b.addPlanner(og.RRTstar(si))
    b.addPlannerAllocator(lambda si_: cbf_ompl.CBFRRTstar(si_, scene, robot, max_iterations=ITERATIONS))
    recorder = cbf_ompl.instrument_benchmark(b, ss, simplify=simplify)
    b.benchmark(ot.Request(0.5, 4096.0, 2, 0.05, False, False, True))  # simplify=True, OMPL's default
    log_path = tmp_path / f"user-{simplify}.log"
    b.saveResultsToFile(str(log_path))
    db = tmp_path / f"user-{simplify}.db"
    # The log reader every OMPL user runs (`python -m ompl.ompl_benchmark_statistics LOG -d DB`,
    # the same code as ot.readBenchmarkLog), its main() called in this process.
    with mock.patch.object(sys, "argv", ["ompl_benchmark_statistics", str(log_path), "-d", str(db)]):
        ompl_benchmark_statistics.main()
    return db, recorder


def _rows(db: Path, sql: str) -> list[tuple]:
    con = sqlite3.connect(db)
    try:
        return con.execute(sql).fetchall()
    finally:
        con.close()


def test_user_benchmark_log_carries_our_columns_progress_and_settings(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.INFO, logger="cbf_ompl.app.user_benchmark"):
        db, _ = _user_benchmark(tmp_path)
    assert any("dynamics-aware shortcuts for our planners" in r.getMessage() for r in caplog.records)
    ours = _rows(
        db,
        "SELECT r.graph_states, r.iterations, r.best_cost, r.qp_solves, r.unsafe_states, r.solution_smoothness, "
        "r.solution_total_turning, r.solution_max_curvature, r.solution_clearance, r.solved, "
        "r.simplified_solution_length, r.solution_length, r.simplified_correct_solution "
        "FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid WHERE p.name = 'geometric_CBFRRTstar'",
    )
    assert len(ours) == 2
    for g, it, cost, qp, unsafe, smooth, turning, curv, clear, solved, simp_len, length, simp_ok in ours:
        assert g >= 1 and 1 <= it <= ITERATIONS and qp >= 1
        if solved:
            assert cost > 0 and unsafe == 0 and smooth >= 0 and turning > 0 and curv > 0 and clear > 0
            # Dynamics-aware: never longer, and checked valid by OMPL. OMPL's
            # Benchmark records "solution length" to 6 significant digits
            # (checked here), our recorder the full double: a path the
            # simplifier cannot shorten (the planner's own path_shortcut has
            # already shortened it) is equal only up to that rounding.
            assert float(f"{length:.6g}") == length
            assert simp_len <= length * (1.0 + 5e-6) and simp_ok == 1
    stock = _rows(
        db,
        "SELECT r.solution_smoothness, r.solution_clearance, r.first_solution_time, r.simplified_solution_length "
        "FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid WHERE p.name = 'geometric_RRTstar' AND r.solved = 1",
    )
    assert stock and all(s is not None and c > 0 and f is not None and sl is not None for s, c, f, sl in stock)
    progress = _rows(
        db,
        "SELECT COUNT(*) FROM progress g JOIN runs r ON r.id = g.runid JOIN plannerConfigs p ON p.id = r.plannerid "
        "WHERE p.name = 'geometric_CBFRRTstar' AND g.best_cost IS NOT NULL",
    )
    assert progress[0][0] > 0
    settings = _rows(db, "SELECT settings FROM plannerConfigs WHERE name = 'geometric_CBFRRTstar'")[0][0]
    assert f"max_iterations = {ITERATIONS}" in settings and "range = " in settings
    # Planner Arena reads it and every page runs.
    from arena_pages import arena_pages

    pages = arena_pages(db)
    assert pages["user-experiment"]["performance"] == 4 and pages["user-experiment"]["progress"] > 0


def test_simplification_off_leaves_our_runs_unsimplified(tmp_path: Path) -> None:
    db, recorder = _user_benchmark(tmp_path, simplify="off")
    cols = {r[1] for r in _rows(db, "PRAGMA table_info(runs)")}
    ours = _rows(
        db,
        "SELECT r.simplified_solution_length FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid "
        "WHERE p.name = 'geometric_CBFRRTstar'",
    )
    assert "simplified_solution_length" in cols  # the stock planner's runs have it
    assert ours and all(v is None for (v,) in ours)
    assert len(recorder.rows["CBFRRTstar"]) == 2


def test_an_uninstrumented_benchmark_is_untouched(tmp_path: Path) -> None:
    scene = cbf_ompl.load_scene("paper")
    robot = cbf_ompl.make_robot("single-integrator")
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    b = ot.Benchmark(ss, "plain")
    b.addPlanner(og.RRT(ss.getSpaceInformation()))
    b.benchmark(ot.Request(0.2, 4096.0, 1, 0.05, False, False, False))
    run = b.getRecordedExperimentData().planners[0].runs[0].to_dict()
    assert "unsafe states INTEGER" not in run and "solution total turning REAL" not in run
    with pytest.raises(cbf_ompl.ParameterError, match="simplify"):
        cbf_ompl.instrument_benchmark(b, simplify="maybe")
