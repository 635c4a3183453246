"""Benchmark figures from awkward databases: nothing solved, a plain Benchmark, control planners (issues 21, 22)."""

from __future__ import annotations

import logging
import math
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from cbf_ompl.app import plotting


def _db(path: Path, runs: list[dict], progress: list[tuple] = ()) -> Path:
    """A database with the tables and columns ``ompl_benchmark_statistics`` writes (the ones read here)."""
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE experiments (id INTEGER PRIMARY KEY, name TEXT)")
    con.execute("CREATE TABLE plannerConfigs (id INTEGER PRIMARY KEY, name TEXT, settings TEXT)")
    cols = ["best_cost", "solution_length", "solution_path_length", "graph_states", "time", "solved"]
    con.execute(
        "CREATE TABLE runs (id INTEGER PRIMARY KEY, experimentid INTEGER, plannerid INTEGER, "
        + ", ".join(f"{c} REAL" for c in cols)
        + ")"
    )
    con.execute("CREATE TABLE progress (runid INTEGER, time REAL, best_cost REAL, iterations INTEGER, vertices INTEGER)")
    con.execute("INSERT INTO experiments VALUES (1, 'e')")
    names: dict[str, int] = {}
    for i, r in enumerate(runs, 1):
        pid = names.setdefault(r["planner"], len(names) + 1)
        con.execute("INSERT OR IGNORE INTO plannerConfigs VALUES (?, ?, '')", (pid, r["planner"]))
        con.execute(
            f"INSERT INTO runs VALUES (?, 1, ?, {', '.join('?' * len(cols))})",
            (i, pid, *[r.get(c) for c in cols]),
        )
    con.executemany("INSERT INTO progress VALUES (?, ?, ?, ?, ?)", progress)
    con.commit()
    con.close()
    return path


def test_nothing_solved_in_a_tiny_time_draws_without_a_log_scale_error(tmp_path: Path) -> None:
    # What `bench --time 1e-5` records: progress rows with no cost and no vertices, no solution.
    runs = [
        {"planner": "geometric_CBFRRTstar", "graph_states": 0, "time": 1e-5, "solved": 0, "solution_length": 0.0},
        {"planner": "geometric_RRTstar", "graph_states": 1, "time": 1e-5, "solved": 0},
    ]
    db = _db(tmp_path / "b.db", runs, [(1, 0.0, None, 0, 0), (1, 1e-5, None, 0, 0), (2, 0.0, None, 0, 0)])
    written = plotting.plot_benchmark(db)
    assert {p.name for p in written} == {"convergence.png", "success.png"}


def _convergence_lines(runs: list[dict], progress: dict[int, np.ndarray]) -> tuple[object, object]:
    fig = plotting.new_figure()
    ax_v, ax_t = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    plotting._convergence(ax_v, ax_t, [{"runid": i, **r} for i, r in enumerate(runs, 1)], progress)
    return ax_v, ax_t


def test_control_planners_are_plotted_in_metres_not_seconds() -> None:
    # oc.RRT's "solution length" is the control duration [s]; the path length column is metres.
    runs = [{"planner": "control_CBFControlRRT", "graph_states": 900, "time": 1.0, "solved": 1,
             "solution_length": 78.5, "solution_path_length": 26.35}]
    ax_v, _ = _convergence_lines(runs, {})
    ys = np.concatenate([c.get_offsets()[:, 1] for c in ax_v.collections])
    assert list(ys) == [26.35]
    # Without the metres column a control run is not drawn at all (never seconds on a metres axis).
    runs[0]["solution_path_length"] = None
    ax_v, _ = _convergence_lines(runs, {})
    ys = [y for c in ax_v.collections for y in c.get_offsets()[:, 1]]
    assert all(math.isnan(y) for y in ys) and 78.5 not in ys


def test_a_plain_benchmarks_planner_without_vertex_counts_is_shown_and_named(
    caplog: pytest.LogCaptureFixture,
) -> None:
    # An uninstrumented Benchmark records our planners with graph_states 0 and no progress.
    runs = [{"planner": "geometric_CBFRRTstar", "graph_states": 0, "time": 1.0, "solved": 1, "solution_length": 17.8}]
    with caplog.at_level(logging.WARNING, logger="cbf_ompl.app.plotting"):
        _, ax_t = _convergence_lines(runs, {})
    assert any("CBFRRTstar" in r.getMessage() and "benchmarks-plain" in r.getMessage() for r in caplog.records)
    labels = ax_t.get_legend_handles_labels()[1]
    assert labels == ["CBFRRTstar (final)"]
