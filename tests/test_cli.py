"""Tests of the ``cbf-ompl`` command line and of the CI/README contract."""

from __future__ import annotations

import argparse
import dataclasses
import logging
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from cbf_ompl.app import cli
from cbf_ompl._logging import LOGGER_NAME, configure_logging, python_log_level
from cbf_ompl.exceptions import CbfOmplError, SceneError

REPO = Path(__file__).resolve().parents[1]



def _replace_run(monkeypatch: pytest.MonkeyPatch, name: str, run: Any) -> None:
    command = dataclasses.replace(cli.COMMANDS[name], run=run)
    monkeypatch.setitem(cli.COMMANDS, name, command)


# --------------------------------------------------------------- help, usage


def test_help_exits_zero_and_lists_subcommands(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: cbf-ompl")
    for name in ("scenes", "demo"):
        assert re.search(rf"^\s+{name}\s+\S", out, re.MULTILINE), f"{name!r} missing from --help:\n{out}"


def test_every_registered_command_has_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert {"scenes", "demo"} <= set(cli.COMMANDS)
    for name in cli.COMMANDS:
        assert cli.main([name, "--help"]) == 0
        assert f"usage: cbf-ompl {name}" in capsys.readouterr().out


def test_python_dash_m_help() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "cbf_ompl", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "usage: cbf-ompl" in proc.stdout
    assert "scenes" in proc.stdout and "demo" in proc.stdout


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["--version"]) == 0
    assert re.fullmatch(r"cbf-ompl \d+\.\d+\.\d+\S*\n", capsys.readouterr().out)


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["no-such-command"],
        ["demo", "--time", "0"],
        ["demo", "--time", "abc"],
        ["demo", "--seed", "-3"],
        ["-v", "-q", "scenes"],
    ],
)
def test_usage_errors_exit_two(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert re.search(r"^cbf-ompl( [a-z]+)?: error: ", err, re.MULTILINE), err
    assert "Traceback" not in err


def test_register_rejects_duplicate_name() -> None:
    with pytest.raises(ValueError, match="already registered"):
        cli.register(cli.COMMANDS["scenes"])


# ------------------------------------------------------------ error handling


def test_library_error_is_one_line_exit_two(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def boom(args: argparse.Namespace) -> int:
        raise SceneError("obstacles[2].radius", -1.0, "must be non-negative\n(and more)", source="x.toml")

    _replace_run(monkeypatch, "scenes", boom)
    assert cli.main(["scenes"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert lines == ["cbf-ompl: error: x.toml: obstacles[2].radius = -1.0: must be non-negative (and more)"]


def test_library_error_traceback_only_with_vv(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def boom(args: argparse.Namespace) -> int:
        raise CbfOmplError("planner failed")

    _replace_run(monkeypatch, "scenes", boom)
    assert cli.main(["-v", "scenes"]) == 2
    assert "Traceback" not in capsys.readouterr().err
    assert cli.main(["scenes", "-vv"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err
    assert err.splitlines()[-1] == "cbf-ompl: error: planner failed"


def test_keyboard_interrupt_exits_130(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    def interrupted(args: argparse.Namespace) -> int:
        raise KeyboardInterrupt

    _replace_run(monkeypatch, "scenes", interrupted)
    assert cli.main(["scenes"]) == 130
    err = capsys.readouterr().err
    assert err.splitlines() == ["cbf-ompl: interrupted"]


def test_library_error_in_subprocess_has_no_traceback(tmp_path: Path) -> None:
    # A fresh interpreter, so nothing of pytest's capture is involved: the
    # child's stderr must be exactly the one error line.
    code = (
        "import sys, dataclasses\n"
        "from cbf_ompl.app import cli\n"
        "from cbf_ompl.exceptions import ParameterError\n"
        "def run(args):\n"
        "    raise ParameterError('v_max', -1.0, 'must be positive')\n"
        "cli.COMMANDS['scenes'] = dataclasses.replace(cli.COMMANDS['scenes'], run=run)\n"
        "sys.exit(cli.main(['scenes']))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False, cwd=tmp_path
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.splitlines() == ["cbf-ompl: error: v_max = -1.0: must be positive"]


# ------------------------------------------------------------------- scenes


def test_scenes_lists_builtin_names(capsys: pytest.CaptureFixture[str]) -> None:
    scene_mod = pytest.importorskip("cbf_ompl.geometry.builtin_scenes")
    names = scene_mod.builtin_scene_names()
    assert cli.main(["scenes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == names
    for name, line in zip(names, lines):
        scene = scene_mod.load_scene(name)
        assert re.search(rf"\b{len(scene.obstacles)} obstacles?\b", line), line


def test_scenes_output_format(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    scene_mod = pytest.importorskip("cbf_ompl.geometry.builtin_scenes")
    from cbf_ompl import Ellipse, Scene

    scenes = {
        "two-discs": Scene(
            bounds=((-1.0, 16.0), (-1.0, 16.5)),
            obstacles=(Ellipse.circle((5.0, 5.0), 1.0), Ellipse.circle((9.0, 2.0), 1.5)),
            robot_radius=0.4,
            start=(0.0, 0.0, 0.0),
            goal=(15.0, 15.0),
            goal_radius=0.5,
            name="two-discs",
        ),
        "empty": Scene(
            bounds=((0.0, 10.0), (0.0, 5.0)),
            obstacles=(),
            robot_radius=0.0,
            start=(1.0, 1.0),
            goal=(9.0, 4.0),
            goal_radius=0.5,
            name="empty",
        ),
    }
    monkeypatch.setattr(scene_mod, "builtin_scene_names", lambda: sorted(scenes))
    monkeypatch.setattr(scene_mod, "load_scene", lambda name: scenes[name])
    assert cli.main(["scenes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2
    assert re.fullmatch(r"empty\s+0 obstacles\s+x \[0, 10\]\s+y \[0, 5\]", lines[0]), lines[0]
    assert re.fullmatch(r"two-discs\s+2 obstacles\s+x \[-1, 16\]\s+y \[-1, 16\.5\]", lines[1]), lines[1]


# --------------------------------------------------------------------- demo


def _fake_demo(run_demo: Any) -> Any:
    """A stand-in for cbf_ompl.app.demo: the real constants, a fake run_demo."""
    import types

    from cbf_ompl.app import demo

    fake = types.ModuleType("cbf_ompl.app.demo")
    fake.run_demo = run_demo  # type: ignore[attr-defined]
    for name in ("DEMO_PLANNERS", "DEMO_ROBOT", "DEMO_SCENE"):
        setattr(fake, name, getattr(demo, name))
    return fake


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--out", "demo.xyz"], "--out = 'demo.xyz': extension '.xyz'"),
        (["--param", "nope=1"], "unknown parameter of adaptive-cbf-rrtstar, rrtstar"),
        (["--param", "rrtstar.goal_bias=1.5"], "--param rrtstar.goal_bias = '1.5': must be in [0, 1]"),
        (["--param", "time_step=0"], "--param adaptive-cbf-rrtstar.time_step = 0.0"),
        (["--robot-param", "lookahead=-1"], "--robot-param lookahead"),
        (["--start", "9.16,2.8"], "inside obstacles[0]"),
    ],
)
def test_demo_bad_settings_fail_before_planning(
    argv: list[str], needle: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    def run_demo(*args: Any, **kwargs: Any) -> dict[str, Any]:
        raise AssertionError("planned despite a bad setting")

    monkeypatch.setitem(sys.modules, "cbf_ompl.app.demo", _fake_demo(run_demo))
    monkeypatch.chdir(tmp_path)
    assert cli.main(["demo", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


def test_demo_passes_options_and_prints_summary(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    calls: list[dict[str, Any]] = []

    def run_demo(out: Path, time_limit: float, seed: int, **settings: Any) -> dict[str, Any]:
        calls.append({"out": out, "time_limit": time_limit, "seed": seed, **settings})
        return {"scene": "fake", "solved": True, "cost": 12.3456789, "goal": [15.0, 11.0], "timing": {"plan_s": 0.5}}

    monkeypatch.setitem(sys.modules, "cbf_ompl.app.demo", _fake_demo(run_demo))

    out = tmp_path / "pic.png"
    argv = ["demo", "--out", str(out), "--time", "0.5", "--seed", "7", "--param", "range=1.25", "--param",
            "adaptive-cbf-rrtstar.time_step=0.04", "--robot-param", "v_max=0.8", "--start", "1.2,2.55", "--goal", "15,11"]
    assert cli.main(argv) == 0
    params = {"adaptive-cbf-rrtstar": {"range": 1.25, "time_step": 0.04}, "rrtstar": {"range": 1.25}}
    assert calls == [
        {"out": out, "time_limit": 0.5, "seed": 7, "params": params, "robot_params": {"v_max": 0.8},
         "start": [1.2, 2.55], "goal": [15.0, 11.0]}
    ]
    lines = capsys.readouterr().out.splitlines()
    assert lines == [
        "scene:  fake",
        "solved: yes",
        "cost:   12.3457",
        "goal:   [15, 11]",
        "timing:",
        "  plan_s: 0.5",
    ]


def test_demo_defaults(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    seen: dict[str, Any] = {}

    def run_demo(out: Path, time_limit: float, seed: int, **settings: Any) -> dict[str, Any]:
        seen.update(out=out, time_limit=time_limit, seed=seed, **settings)
        return {}

    monkeypatch.setitem(sys.modules, "cbf_ompl.app.demo", _fake_demo(run_demo))
    assert cli.main(["demo"]) == 0
    assert seen == {
        "out": Path("demo.png"), "time_limit": 5.0, "seed": 1,
        "params": {"adaptive-cbf-rrtstar": {}, "rrtstar": {}}, "robot_params": {}, "start": None, "goal": None,
    }


def test_demo_missing_module_is_one_line_error(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "cbf_ompl.app.demo", None)  # makes the import fail
    assert cli.main(["demo"]) == 2
    assert capsys.readouterr().err.splitlines() == [
        "cbf-ompl: error: the demo is not available in this version of cbf-ompl"
    ]


# ------------------------------------------------------------------ logging


@pytest.mark.parametrize(
    ("verbosity", "level", "ompl_name"),
    [
        (-1, logging.ERROR, "LOG_ERROR"),
        (0, logging.WARNING, "LOG_WARN"),
        (1, logging.INFO, "LOG_INFO"),
        (2, logging.DEBUG, "LOG_DEBUG"),
        (5, logging.DEBUG, "LOG_DEBUG"),
    ],
)
def test_configure_logging_levels(verbosity: int, level: int, ompl_name: str) -> None:
    from ompl import util as ou

    configure_logging(verbosity)
    configure_logging(verbosity)  # idempotent: one handler, not two
    logger = logging.getLogger(LOGGER_NAME)
    assert python_log_level(verbosity) == level
    assert logger.level == level
    assert sum(1 for h in logger.handlers if getattr(h, "_cbf_ompl_cli_handler", False)) == 1
    assert ou.getLogLevel() == getattr(ou, ompl_name)


def test_main_sets_ompl_to_warn_by_default(monkeypatch: pytest.MonkeyPatch) -> None:
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_DEBUG)
    _replace_run(monkeypatch, "scenes", lambda args: 0)
    assert cli.main(["scenes"]) == 0
    assert ou.getLogLevel() == ou.LOG_WARN


# --------------------------------------------------------- CI/README contract


def _readme_commands() -> list[str]:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    return re.findall(r"```bash\n(.+?)\n```", text)


def test_ci_runs_exactly_the_readme_test_command() -> None:
    commands = _readme_commands()
    tests = [c for c in commands if "pytest" in c]
    assert len(tests) == 1, commands
    ci_lines = (REPO / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert tests[0] in ci_lines


def test_readme_main_command_runs_the_demo() -> None:
    commands = _readme_commands()
    assert any(c.endswith("pip install -e . && cbf-ompl demo") for c in commands), commands


def test_main_job_needs_only_core_dependencies() -> None:
    """The README's first command installs without extras and runs the demo, which draws a figure."""
    import tomllib
    from pathlib import Path

    pyproject = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    core = {d.split("==")[0].split(";")[0].strip().lower() for d in pyproject["project"]["dependencies"]}
    assert "matplotlib" in core
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert "pip install -e . && cbf-ompl demo" in readme
