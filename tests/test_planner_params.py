"""OMPL-style settings on the command line: --param, --robot-param, --start, --goal and early output checks."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path
from typing import Any

import pytest
from ompl import control as oc
from ompl import geometric as og
from ompl import tools as ot
from ompl import util as ou

from cbf_ompl.app import cli
from cbf_ompl.exceptions import ParameterError
from cbf_ompl.app.planner_params import (
    STOCK_PARAMS,
    apply_stock_params,
    config_entries,
    parse_assignments,
    planner_param_values,
    resolve_planner_params,
    stock_param_table,
)
from cbf_ompl.app.planners import PLANNERS, check_planner_params, stock_class
from cbf_ompl.robots import make_robot
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.ompl_edge.setups import make_control_setup, make_geometric_setup


def _recorded_common(setup: Any, alloc: Any, tmp_path: Path) -> dict[str, str]:
    """What OMPL's own Benchmark writes as a planner's common properties (its ParamSet)."""
    b = ot.Benchmark(setup, "params")
    b.addPlannerAllocator(alloc)
    req = ot.Request(
        maxTime=0.05, maxMem=1000.0, runCount=1, timeBetweenUpdates=0.05,
        displayProgress=False, saveConsoleOutput=False, simplify=False,
    )
    b.benchmark(req)
    log = tmp_path / "params.log"
    b.saveResultsToFile(str(log))
    lines = log.read_text().splitlines()
    i = next(k for k, line in enumerate(lines) if line.endswith("common properties"))
    entries = lines[i + 1 : i + 1 + int(lines[i].split()[0])]
    return dict(line.split(" = ", 1) for line in entries)


@pytest.mark.parametrize("cls", [og.RRT, og.RRTstar, og.InformedRRTstar, og.BITstar, oc.RRT], ids=lambda c: c.__module__ + "." + c.__name__)
def test_stock_table_names_are_what_ompls_benchmark_records(cls: type, tmp_path: Path) -> None:
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    setup = make_control_setup(scene, robot) if cls is oc.RRT else make_geometric_setup(scene, robot)
    table = stock_param_table(cls)
    assert table, cls
    # A value other than the default for each numeric parameter, set through the table's setter.
    changed = {n: (0.25 if p.high <= 1.0 else 7) for n, p in table.items() if p.kind != "bool"}
    ou.setLogLevel(ou.LOG_ERROR)

    def alloc(si: Any) -> Any:
        planner = cls(si)
        apply_stock_params(planner, changed)
        return planner

    common = _recorded_common(setup, alloc, tmp_path)
    assert set(table) <= set(common), set(table) - set(common)
    for name, value in changed.items():
        assert float(common[name]) == value, (name, common[name])


def test_every_stock_registry_planner_has_a_table() -> None:
    for spec in PLANNERS.values():
        if not spec.ours:
            assert stock_class(spec) is not None and stock_param_table(stock_class(spec)), spec.name
    assert set(STOCK_PARAMS) == {"RRT", "RRTConnect", "control.RRT", "RRTstar", "InformedRRTstar", "BITstar"}


def test_the_wheel_binds_setters_but_no_paramset() -> None:
    # The fact the table exists for (DEVELOPERS.md): params() is not usable from Python.
    si = make_geometric_setup(load_scene("empty"), make_robot("single-integrator")).getSpaceInformation()
    planner = og.RRTstar(si)
    with pytest.raises(TypeError):
        planner.params()
    for pspec in stock_param_table(og.RRTstar).values():
        assert callable(getattr(planner, pspec.setter)) and callable(getattr(planner, pspec.getter))


def test_resolve_applies_plain_names_to_every_planner_that_has_them() -> None:
    raw = parse_assignments(["range=0.8", "cbf-rrtstar.time_step=0.02", "use_k_nearest=0"], "--param")
    params = resolve_planner_params(["rrtstar", "cbf-rrtstar", "control-rrt"], raw)
    assert params == {
        "rrtstar": {"range": 0.8, "use_k_nearest": False},
        "cbf-rrtstar": {"range": 0.8, "time_step": 0.02},
        "control-rrt": {},
    }


@pytest.mark.parametrize(
    ("planners", "items", "needle"),
    [
        (["rrtstar"], ["rnage=1"], "unknown parameter of rrtstar"),
        (["rrtstar"], ["range=-1"], "must be in (0, inf]"),
        (["rrtstar"], ["goal_bias=1.5"], "must be in [0, 1]"),
        (["rrtstar"], ["number_sampling_attempts=2.5"], "must be an integer"),
        (["rrtstar"], ["use_k_nearest=maybe"], "must be a bool"),
        (["cbf-rrtstar"], ["qp_backend=nope"], "must be one of"),
        (["rrtstar"], ["cbf-rrtstar.range=1"], "not a planner of this run"),
        (["rrtstar"], ["range"], "expected NAME=VALUE"),
        (["rrtstar"], ["range=1", "range=2"], "given twice"),
    ],
)
def test_bad_params_are_typed_errors(planners: list[str], items: list[str], needle: str) -> None:
    with pytest.raises(ParameterError, match=None) as info:
        resolve_planner_params(planners, parse_assignments(items, "--param"))
    assert needle in str(info.value)


def test_our_planners_check_ranges_when_built() -> None:
    scene, robot = load_scene("paper"), make_robot("unicycle")
    with pytest.raises(ParameterError, match="alpha1 \\* dt .*time_step"):
        check_planner_params("cbf-rrtstar", scene, robot, {"time_step": 0.5, "alpha1": 4.0})
    values = check_planner_params("cbf-rrtstar", scene, robot, {"range": 0.9})
    assert values["range"] == 0.9 and values["time_step"] == 0.05


def test_config_entries_are_written_as_ompl_writes_a_paramset() -> None:
    entries = config_entries({"range": 0.9, "path_shortcut": False, "qp_backend": "daqp"}, {"v_max": 0.8})
    assert entries == {"range": "0.9", "path_shortcut": "0", "qp_backend": "daqp", "robot.v_max": "0.8"}


# --------------------------------------------------------------------- CLI


def _no_planning(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("planning started despite a bad argument")

    monkeypatch.setattr("cbf_ompl.app.plan.plan_once", refuse)
    monkeypatch.setattr("cbf_ompl.app.benchmark.run_benchmark", refuse)


_PLAN = ["plan", "paper", "--robot", "unicycle", "--planner", "cbf-rrtstar", "--time", "0.2"]
_BENCH = ["bench", "paper", "--robot", "unicycle", "--planners", "rrtstar,cbf-rrtstar", "--runs", "1", "--time", "0.1"]


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        ([*_PLAN, "--plot", "OUT/run.xyz"], "--plot = 'OUT/run.xyz': extension '.xyz'"),
        ([*_PLAN, "--plot", "OUT/run"], "no extension"),
        ([*_PLAN, "--json", "OUT/run.txt"], "--json = 'OUT/run.txt': extension '.txt'"),
        ([*_PLAN, "--json", "FILE/run.json"], "--json"),
        ([*_PLAN, "--param", "rnage=1"], "unknown parameter of cbf-rrtstar"),
        ([*_PLAN, "--param", "range=0"], "--param cbf-rrtstar.range = 0.0: must be in (0.0, inf]"),
        ([*_PLAN, "--robot-param", "v_max=-1"], "--robot-param v_max"),
        ([*_PLAN, "--robot-param", "wheels=3"], "unknown parameter of unicycle"),
        ([*_PLAN, "--start", "9.16,2.8"], "start = [9.16, 2.8]: position [9.16, 2.8] is inside obstacles[0]"),
        ([*_PLAN, "--start", "1,2,3,4,5"], "start = [1.0, 2.0, 3.0, 4.0, 5.0]"),
        ([*_PLAN, "--start", "1.2,2.55,0,0"], "start_velocity"),
        ([*_PLAN, "--goal", "30,1"], "goal = [30.0, 1.0]: is outside the bounds"),
        ([*_BENCH, "--out", "FILE", "--param", "range=1"], "--out"),
        ([*_BENCH, "--out", "OUT", "--param", "time_step=2"], "--param cbf-rrtstar.time_step"),
        ([*_BENCH, "--out", "OUT", "--param", "rrtstar.exact_tolerance=1"], "unknown parameter of rrtstar"),
        ([*_BENCH, "--out", "OUT", "--robot-param", "clf=x"], "clf"),
    ],
)
def test_bad_settings_and_outputs_fail_before_planning(
    argv: list[str], needle: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "FILE").write_text("x")
    _no_planning(monkeypatch)
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("cbf-ompl: error: ") and needle in err[0], err


def test_plan_records_params_robot_params_start_and_goal(tmp_path: Path) -> None:
    out = tmp_path / "run.json"
    argv = ["-q", "plan", "empty", "--robot", "unicycle", "--planner", "rrtstar", "--time", "0.1", "--json", str(out),
            "--param", "range=0.75", "--param", "goal_bias=0.2", "--robot-param", "v_max=0.6",
            "--start", "2,2,1.5", "--goal", "8,7"]
    assert cli.main(argv) == 0
    rec = json.loads(out.read_text())
    assert rec["planner_params"]["range"] == 0.75 and rec["planner_params"]["goal_bias"] == 0.2
    assert rec["planner_params"]["rewire_factor"] == pytest.approx(1.1)  # every parameter, as OMPL records them
    assert rec["robot_params"]["v_max"] == 0.6 and rec["robot_params"]["lookahead"] == 0.2
    assert rec["start"] == [2.0, 2.0, 1.5] and rec["goal"] == [8.0, 7.0]
    assert rec["path"][0][:3] == [2.0, 2.0, 1.5]


def test_plan_our_planner_gets_its_params(tmp_path: Path) -> None:
    out = tmp_path / "run.json"
    argv = ["-q", "plan", "empty", "--robot", "single-integrator", "--planner", "cbf-rrtstar", "--time", "5",
            "--json", str(out), "--param", "max_iterations=40", "--param", "time_step=0.04"]
    assert cli.main(argv) == 0
    rec = json.loads(out.read_text())
    assert rec["planner_params"]["max_iterations"] == 40 and rec["planner_params"]["time_step"] == 0.04
    assert rec["iterations"] == 40


def test_bench_records_params_in_the_planner_configuration(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    argv = ["-q", "bench", "empty", "--robot", "unicycle", "--planners", "rrtstar,cbf-rrtstar", "--runs", "1",
            "--time", "0.1", "--iterations", "30", "--out", str(out), "--no-plots", "--param", "range=0.9",
            "--param", "cbf-rrtstar.time_step=0.04", "--robot-param", "v_max=0.8", "--start", "2,2"]
    assert cli.main(argv) == 0
    con = sqlite3.connect(out / "benchmark.db")
    try:
        settings = dict(con.execute("SELECT name, settings FROM plannerConfigs").fetchall())
    finally:
        con.close()
    # OMPL's reader joins the "name = value" lines with ";" (each keeps its newline).
    stock, ours = ([e.strip() for e in settings[k].split(";")] for k in ("geometric_RRTstar", "geometric_CBFRRTstar"))
    assert "range = 0.9" in stock and "robot.v_max = 0.8" in stock
    assert {"range = 0.9", "time_step = 0.04", "max_iterations = 30", "robot.v_max = 0.8"} <= set(ours)
    assert "rewire_factor = 6.0" in ours  # every parameter of ours, as OMPL writes every one of a stock planner
    assert (out / "scenes" / "empty.toml").is_file()
    assert load_scene(str(out / "scenes" / "empty.toml")).start == (2.0, 2.0)


def test_planner_param_values_of_stock_planners_read_the_getters() -> None:
    si = make_geometric_setup(load_scene("empty"), make_robot("single-integrator")).getSpaceInformation()
    planner = og.RRTstar(si)
    apply_stock_params(planner, {"range": 0.3, "delay_collision_checking": False})
    values = planner_param_values(planner)
    assert values["range"] == pytest.approx(0.3) and values["delay_collision_checking"] is False
    assert set(values) == set(stock_param_table(og.RRTstar))
