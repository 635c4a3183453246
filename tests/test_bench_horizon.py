"""``bench --horizon``: a moving scene's space-time horizon reaches every run's setup; bad horizons fail first."""

from __future__ import annotations

from pathlib import Path

import pytest

from cbf_ompl.app import cli
from cbf_ompl.app.bench_runs import _build_context
from cbf_ompl.app.benchmark import make_tasks, run_benchmark
from cbf_ompl.exceptions import ParameterError
from cbf_ompl.ompl_edge.setups import setup_parts


@pytest.mark.parametrize("planner", ["rrt", "cbf-control-rrt"])
def test_tasks_carry_the_horizon_into_their_setups(tmp_path: Path, planner: str) -> None:
    tasks = make_tasks(["corridor_crossing"], "single-integrator", [planner], 1, 0.5, 1, tmp_path, horizon=25.0)
    assert [t.horizon for t in tasks] == [25.0]
    assert setup_parts(_build_context(tasks[0]).setup).horizon == 25.0
    default = make_tasks(["corridor_crossing"], "single-integrator", [planner], 1, 0.5, 1, tmp_path)[0]
    assert default.horizon is None
    assert setup_parts(_build_context(default).setup).horizon != 25.0


@pytest.mark.parametrize(
    ("scene", "horizon", "needle"),
    [
        ("empty", 30.0, "applies to moving scenes only (scene 'empty' stands still)"),
        ("corridor_crossing", 2.0, "is shorter than"),
    ],
)
def test_run_benchmark_refuses_a_bad_horizon_before_any_run(tmp_path: Path, scene: str, horizon: float, needle: str) -> None:
    with pytest.raises(ParameterError) as err:
        run_benchmark([scene], "single-integrator", ["rrt"], 1, 0.5, tmp_path / "out", horizon=horizon, plots=False,
                      progress_bar=False)
    assert err.value.field == "horizon" and err.value.value == horizon and needle in str(err.value)
    assert not (tmp_path / "out" / "benchmark.db").exists()


@pytest.mark.parametrize(
    ("scene", "horizon", "needle"),
    [
        ("empty", "30", "--horizon = 30.0: applies to moving scenes only"),
        ("corridor_crossing", "2", "--horizon = 2.0: is shorter than"),
        ("corridor_crossing", "-1", "--horizon"),
    ],
)
def test_bench_cli_bad_horizon_is_one_line(
    tmp_path: Path, scene: str, horizon: str, needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["bench", scene, "--robot", "single-integrator", "--planners", "rrt", "--runs", "1", "--time", "0.2",
            "--out", str(tmp_path / "out"), "--no-plots", "--horizon", horizon]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("cbf-ompl: error: ") and needle in err[0], err
