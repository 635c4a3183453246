"""Every Planner Arena 1.0.1 page on databases that ``cbf-ompl bench`` writes, without a browser.

The pages' queries and plots are run by ``tests/arena_pages.py``; the
browser check of the real app is ``benchmarks/arena_check.py`` (outside CI).
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from cbf_ompl.app import benchmark

pytest.importorskip("plannerarena.database", reason="plannerarena is not installed")

import polars as pl  # noqa: E402 - after the skip
from arena_pages import arena_pages  # noqa: E402
from plannerarena import database  # noqa: E402


@pytest.fixture(scope="module")
def two_scene_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("arena")
    benchmark.run_benchmark(
        ["paper", "empty"],
        "unicycle",
        ["rrtstar", "cbf-rrtstar", "control-rrt", "cbf-rrtstar-control"],
        4,
        0.3,
        out,
        jobs=4,
        plots=False,
        progress_bar=False,
        max_iterations=200,
    )
    return out / "benchmark.db"


def test_every_page_works_on_a_two_scene_four_job_database(two_scene_db: Path) -> None:
    pages = arena_pages(two_scene_db)
    assert set(pages) == {
        "paper-unicycle-geometric",
        "paper-unicycle-control",
        "empty-unicycle-geometric",
        "empty-unicycle-control",
    }
    for problem, rows in pages.items():
        assert rows["performance"] == 8, problem  # 2 planners per scene and kind x 4 runs
        assert rows["progress"] > 0, problem


def test_no_experiment_parameters_versions_and_seeds_in_the_setup_text(two_scene_db: Path) -> None:
    data = database.load_database(str(two_scene_db))
    assert data["parameters"] == []
    con = sqlite3.connect(two_scene_db)
    try:
        setups = [r[0] for r in con.execute("SELECT setup FROM experiments")]
        settings = [r[0] for r in con.execute("SELECT settings FROM plannerConfigs")]
    finally:
        con.close()
    assert len(setups) == 32  # one experiment per run: 2 scenes x 4 planners x 4 runs
    assert all(
        "shard seed = " in s and "run seed = " in s and "cbf-ompl version = " in s and "ompl version = " in s
        for s in setups
    )
    assert all("seed INTEGER = " in s and "ompl version VARCHAR(32) = " in s for s in settings)


def test_an_experiment_parameter_breaks_the_progress_page(two_scene_db: Path, tmp_path: Path) -> None:
    """The check can fail: a database with one parameter column, as bench wrote before."""
    db = tmp_path / "with_parameter.db"
    db.write_bytes(two_scene_db.read_bytes())
    con = sqlite3.connect(db)
    try:
        con.execute("ALTER TABLE experiments ADD COLUMN cbf_ompl_version VARCHAR(32)")
        con.execute("UPDATE experiments SET cbf_ompl_version = '0.1.0'")
        con.commit()
    finally:
        con.close()
    with pytest.raises(pl.exceptions.ColumnNotFoundError, match="cbf ompl version"):
        arena_pages(db)
