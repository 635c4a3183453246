"""Issue 22's input hardening: scene and map files, the command line's checks, the bench's arguments.

Each test failed before its fix (the issue's "Bad" items 3-8 and its
"Weak" list); the catalogue of older cases is ``tests/test_bad_input.py``.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import struct
import threading
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from cbf_ompl.app import cli
from cbf_ompl.exceptions import CbfOmplError, ParameterError, SceneError
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.geometry import mapfile, scene_file
from cbf_ompl.geometry.mapfile import load_map
from cbf_ompl.geometry.scene import Scene

GOOD = {
    "name": "good",
    "bounds": [[0.0, 10.0], [0.0, 10.0]],
    "robot_radius": 0.1,
    "start": [1.0, 1.0],
    "goal": [9.0, 9.0],
    "goal_radius": 0.5,
    "obstacles": [{"kind": "circle", "center": [5.0, 5.0], "radius": 1.0}],
}
GOOD_TOML = 'name = "good"\nbounds = [[0.0, 10.0], [0.0, 10.0]]\nstart = [1.0, 1.0]\ngoal = [9.0, 9.0]\ngoal_radius = 0.5\n'
MAP_YAML = "image: map.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\n"


def _room(n: int = 40) -> np.ndarray:
    px = np.full((n, n), 254, dtype=np.uint8)
    px[:2, :] = px[-2:, :] = 0
    px[:, :2] = px[:, -2:] = 0
    return px


def _write_map(tmp: Path, yaml: str = MAP_YAML) -> Path:
    Image.fromarray(_room()).save(tmp / "map.pgm")
    (tmp / "map.yaml").write_text(yaml, encoding="utf-8")
    return tmp / "map.yaml"


@contextlib.contextmanager
def _unblocking(fifo: Path, after: float = 3.0) -> Iterator[None]:
    """Open ``fifo`` for writing after ``after`` s, so a reader that blocks on it ends (the test then fails, not hangs)."""
    done = threading.Event()

    def writer() -> None:
        if done.wait(after):
            return
        try:
            # O_NONBLOCK on a write end fails with ENXIO unless a reader is
            # there: a blocked reader is, so this unblocks it at once.
            fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        except OSError:
            return
        os.close(fd)

    thread = threading.Thread(target=writer, daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join(timeout=5)


def _one_error_line(code: int, err: str) -> str:
    assert code == cli.EXIT_ERROR, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("cbf-ompl: error: "), lines[0]
    return lines[0]


# ------------------------------------------------------------ JSON and TOML files


def test_json_duplicate_key_is_refused(tmp_path: Path) -> None:
    text = json.dumps(GOOD)[:-1] + ', "goal_radius": 2.0}'
    path = tmp_path / "dup.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(SceneError) as info:
        Scene.from_file(path)
    assert info.value.field == "goal_radius"
    assert "repeated key" in str(info.value) and "dup.json" in str(info.value)


def test_json_duplicate_key_in_an_obstacle_is_refused(tmp_path: Path) -> None:
    text = json.dumps(GOOD).replace('"radius": 1.0', '"radius": 1.0, "radius": 0.5')
    path = tmp_path / "dup.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(SceneError, match="radius"):
        Scene.from_file(path)


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("deep.json", '{"start": ' + "[" * 100_000 + "]" * 100_000 + "}"),
        ("deep.toml", "start = " + "[" * 5_000 + "]" * 5_000 + "\n"),
        # Parses, but is deeper than any scene: refused before the checks recurse.
        ("nested.json", '{"start": ' + "[" * 500 + "1" + "]" * 500 + "}"),
    ],
)
def test_deeply_nested_file_is_one_scene_error(tmp_path: Path, name: str, text: str) -> None:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    with pytest.raises(SceneError) as info:
        Scene.from_file(path)
    message = str(info.value)
    assert "nested" in message and name in message
    assert len(message) < 500


def test_nesting_limit_leaves_room_for_scenes() -> None:
    assert scene_file.MAX_NESTING >= 8


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_utf8_byte_order_mark_is_accepted(tmp_path: Path, suffix: str) -> None:
    text = GOOD_TOML if suffix == ".toml" else json.dumps(GOOD)
    path = tmp_path / f"bom{suffix}"
    path.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    scene = Scene.from_file(path)
    assert scene.goal == (9.0, 9.0)


@pytest.mark.parametrize("value", [None, 3, ["a.toml"]])
def test_from_file_of_a_non_path_is_a_scene_error(value: Any) -> None:
    with pytest.raises(SceneError) as info:
        Scene.from_file(value)
    assert info.value.field == "path" and type(value).__name__ in str(info.value)
    with pytest.raises(SceneError) as info:
        load_scene(value)
    assert info.value.field == "scene"


def test_directory_as_scene_says_directory(tmp_path: Path) -> None:
    folder = tmp_path / "scenes.toml"
    folder.mkdir()
    for call in (load_scene, Scene.from_file):
        with pytest.raises(SceneError, match="is a directory"):
            call(folder)
    with pytest.raises(SceneError, match="is a directory"):
        load_scene(str(tmp_path))


def test_fifo_as_scene_file_is_refused_without_opening(tmp_path: Path) -> None:
    fifo = tmp_path / "scene.toml"
    os.mkfifo(fifo)
    with _unblocking(fifo), pytest.raises(SceneError, match="FIFO"):
        Scene.from_file(fifo)


# ------------------------------------------------------------------- map files


def test_map_origin_needs_three_entries(tmp_path: Path) -> None:
    for origin in ("[0.0, 0.0]", "[0.0]", "[0.0, 0.0, 0.0, 0.0]"):
        path = _write_map(tmp_path, MAP_YAML.replace("[0.0, 0.0, 0.0]", origin))
        with pytest.raises(SceneError) as info:
            load_map(path)
        assert info.value.field == "map.origin" and "[x, y, yaw]" in str(info.value)


def test_fifo_as_map_yaml_is_refused(tmp_path: Path) -> None:
    fifo = tmp_path / "map.yaml"
    os.mkfifo(fifo)
    with _unblocking(fifo), pytest.raises(SceneError) as info:
        load_map(fifo)
    assert info.value.field == "map" and "FIFO" in str(info.value)


def test_fifo_as_map_image_is_refused(tmp_path: Path) -> None:
    (tmp_path / "map.yaml").write_text(MAP_YAML, encoding="utf-8")
    fifo = tmp_path / "map.pgm"
    os.mkfifo(fifo)
    with _unblocking(fifo), pytest.raises(SceneError) as info:
        load_map(tmp_path / "map.yaml")
    assert info.value.field == "map.image" and "FIFO" in str(info.value)


def _png_header(width: int, height: int) -> bytes:
    """A PNG whose header claims ``width`` x ``height`` grey pixels, with no pixel data."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IEND", b"")


@pytest.mark.parametrize(
    ("name", "data"),
    [
        # 400 Mpx: Pillow's DecompressionBombError; 100 Mpx: its warning; both headers only.
        ("map.pgm", b"P5\n20000 20000\n255\n"),
        ("map.pgm", b"P5\n10000 10000\n255\n"),
        ("map.png", _png_header(20000, 20000)),
        ("map.png", _png_header(9000, 8000)),
    ],
)
def test_huge_map_image_is_one_line_from_its_header(
    tmp_path: Path, name: str, data: bytes, recwarn: pytest.WarningsRecorder
) -> None:
    (tmp_path / name).write_bytes(data)
    (tmp_path / "map.yaml").write_text(MAP_YAML.replace("map.pgm", name), encoding="utf-8")
    with pytest.raises(SceneError) as info:
        load_map(tmp_path / "map.yaml")
    assert info.value.field == "map.image"
    assert "too large" in str(info.value) and f"{mapfile.MAX_MAP_CELLS:,}" in str(info.value)
    assert "\n" not in str(info.value)
    assert not [w for w in recwarn if "DecompressionBomb" in type(w.message).__name__]


def test_map_cell_limit_is_below_pillows_warning() -> None:
    assert mapfile.MAX_MAP_CELLS < Image.MAX_IMAGE_PIXELS


def test_bounds_beyond_the_map_are_unknown(tmp_path: Path) -> None:
    _write_map(tmp_path)
    keys = {"map": str(tmp_path / "map.yaml"), "start": [1.0, 1.0], "goal": [3.0, 3.0], "robot_radius": 0.1}
    far_outside = np.array([[-0.8, 2.0], [2.0, 4.8], [4.9, 4.9]])
    blocked = Scene.from_dict({**keys, "bounds": [[-1.0, 5.0], [-1.0, 5.0]]})
    assert not blocked.is_free(far_outside).any()
    assert not any(blocked.is_free_xy(x, y) for x, y in far_outside)
    assert blocked.map is not None and blocked.map.extent == ((-1.0, 5.0), (-1.0, 5.0))
    free = Scene.from_dict({**keys, "bounds": [[-1.0, 5.0], [-1.0, 5.0]], "unknown": "free"})
    assert free.is_free(far_outside).all()
    # Written and read back, the scene is the same.
    path = tmp_path / "copy.toml"
    blocked.write(path)
    assert Scene.from_file(path) == blocked


def test_bounds_far_beyond_the_map_are_refused(tmp_path: Path) -> None:
    _write_map(tmp_path)
    keys = {"map": str(tmp_path / "map.yaml"), "start": [1.0, 1.0], "goal": [3.0, 3.0]}
    with pytest.raises(SceneError) as info:
        Scene.from_dict({**keys, "bounds": [[-1e4, 1e4], [-1e4, 1e4]], "goal_radius": 0.5})
    assert info.value.field == "bounds" and f"{mapfile.MAX_MAP_CELLS:,}" in str(info.value)


# ------------------------------------------------------------------ command line


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["plan", "empty", "--robot", "unicycle", "--planner", "rrt", "--time", "0"], ("--time", "'0'")),
        (["plan", "empty", "--robot", "unicycle", "--planner", "rrt", "--time", "1", "--seed", "abc"],
         ("--seed", "'abc'")),
        (["bench", "empty", "--robot", "unicycle", "--planners", "rrt", "--time", "1", "--runs", "0", "--out", "x"],
         ("--runs", "'0'")),
        (["bench", "empty", "--robot", "unicycle", "--planners", "rrt", "--time", "1", "--runs", "1", "--out", "x",
          "--jobs", "-1"], ("--jobs", "'-1'")),
        (["-v", "-q", "scenes"], ("-q/--quiet", "-v/--verbose")),
        (["plan", "empty", "--robot", "unicycle"], ("required", "--planner")),
        (["no-such-command"], ("'no-such-command'",)),
    ],
)
def test_usage_error_is_one_line(argv: list[str], words: tuple[str, ...], capsys: Any) -> None:
    capsys.readouterr()
    code = cli.main(argv)
    line = _one_error_line(code, capsys.readouterr().err)
    for word in words:
        assert word in line, line
    assert "usage:" not in line


@pytest.mark.parametrize("command", ["plan", "bench"])
@pytest.mark.parametrize("seconds", ["1e10", "inf", "1e300"])
def test_time_beyond_the_limit_is_refused(command: str, seconds: str, tmp_path: Path, capsys: Any) -> None:
    from cbf_ompl.app.plan import MAX_TIME_LIMIT

    argv = (
        ["plan", "empty", "--robot", "unicycle", "--planner", "rrt"]
        if command == "plan"
        else ["bench", "empty", "--robot", "unicycle", "--planners", "rrt", "--runs", "1", "--out", str(tmp_path / "o")]
    )
    capsys.readouterr()
    line = _one_error_line(cli.main([*argv, "--time", seconds]), capsys.readouterr().err)
    assert "--time" in line and seconds in line
    if seconds != "inf":
        assert f"{MAX_TIME_LIMIT:g}" in line
    assert not (tmp_path / "o").exists()


def test_plan_once_refuses_a_time_beyond_the_limit() -> None:
    from cbf_ompl.app.plan import MAX_TIME_LIMIT, check_time_limit, plan_once
    from cbf_ompl.robots import make_robot

    check_time_limit(MAX_TIME_LIMIT)
    with pytest.raises(ParameterError) as info:
        plan_once(load_scene("empty"), make_robot("unicycle"), "rrt", 1e10)
    assert info.value.field == "time" and "1e+09" in str(info.value)


def _di_scene(tmp: Path, velocity: str = "[5.0, 0.0]") -> Path:
    text = load_scene("double_integrator").to_toml().replace("start_velocity = [0.0, 0.0]", f"start_velocity = {velocity}")
    assert velocity in text
    path = tmp / "fast.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("planner", ["cbf-rrtstar", "cbf-control-rrt", "rrt"])
def test_double_integrator_start_above_v_max_is_refused(planner: str, tmp_path: Path, capsys: Any) -> None:
    base = ["--robot", "double-integrator", "--planner", planner, "--time", "0.5"]
    capsys.readouterr()
    line = _one_error_line(cli.main(["plan", str(_di_scene(tmp_path)), *base]), capsys.readouterr().err)
    assert "start_velocity = [5.0, 0.0]" in line and "v_max = 1.0" in line
    line = _one_error_line(
        cli.main(["plan", "double_integrator", *base, "--start", "1.2,2.55,5,5"]), capsys.readouterr().err
    )
    assert "start = [1.2, 2.55, 5.0, 5.0]" in line and "v_max" in line


def test_bench_with_a_fast_start_is_refused_before_any_run(tmp_path: Path, capsys: Any) -> None:
    argv = ["bench", str(_di_scene(tmp_path)), "--robot", "double-integrator", "--planners", "cbf-control-rrt,rrt",
            "--runs", "2", "--time", "0.3", "--out", str(tmp_path / "o")]
    capsys.readouterr()
    line = _one_error_line(cli.main(argv), capsys.readouterr().err)
    assert "start_velocity" in line and "fast.toml" in line
    assert not (tmp_path / "o").exists()


def test_setups_refuse_a_start_above_v_max() -> None:
    import dataclasses

    from cbf_ompl.ompl_edge.setups import make_control_setup, make_geometric_setup
    from cbf_ompl.robots import make_robot

    scene = dataclasses.replace(load_scene("double_integrator"), start_velocity=(0.0, -1.5))
    robot = make_robot("double-integrator")
    for make in (make_control_setup, make_geometric_setup):
        with pytest.raises(SceneError) as info:
            make(scene, robot)
        assert info.value.field == "start_velocity" and "-1.5" in str(info.value)
    make_geometric_setup(dataclasses.replace(scene, start_velocity=(1.0, -1.0)), robot)  # on the box: fine


def test_stock_planner_is_not_polled_after_an_invalid_start() -> None:
    from ompl import base as ob

    from cbf_ompl.app import plan

    class Setup:
        calls = 0

        def solve(self, seconds: float) -> Any:
            Setup.calls += 1
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_START)

        def haveExactSolutionPath(self) -> bool:  # noqa: N802 - OMPL's name
            return False

        def getPlanner(self) -> Any:  # noqa: N802 - OMPL's name
            return object()  # no bestCost: the first-solution clock stays off

    spec = plan.get_spec("control-rrt")
    timing = plan._solve_stock(Setup(), spec, 0.3)
    assert Setup.calls == 1
    assert "Invalid start" in timing["status"]


def test_output_under_a_file_names_the_file(tmp_path: Path, capsys: Any) -> None:
    (tmp_path / "a-file").write_text("x", encoding="utf-8")
    argv = ["plan", "empty", "--robot", "unicycle", "--planner", "rrt", "--time", "0.05",
            "--json", str(tmp_path / "a-file" / "sub" / "out.json")]
    capsys.readouterr()
    line = _one_error_line(cli.main(argv), capsys.readouterr().err)
    assert "a-file is a file, not a folder" in line and "File exists" not in line


def test_json_output_onto_the_scene_is_refused(tmp_path: Path, capsys: Any) -> None:
    scene = tmp_path / "scene.json"
    scene.write_text(load_scene("empty").to_json(), encoding="utf-8")
    before = scene.read_text(encoding="utf-8")
    capsys.readouterr()
    for out in (str(scene), str(tmp_path / "." / "scene.json")):
        argv = ["plan", str(scene), "--robot", "unicycle", "--planner", "rrt", "--time", "0.05", "--json", out]
        line = _one_error_line(cli.main(argv), capsys.readouterr().err)
        assert "--json" in line and "is an input" in line
    assert scene.read_text(encoding="utf-8") == before


def test_two_scene_bench_names_the_scene_of_a_bad_goal(tmp_path: Path, capsys: Any) -> None:
    # (14, 14) is inside paper's bounds but outside empty's.
    argv = ["bench", "paper", "empty", "--robot", "unicycle", "--planners", "rrt", "--runs", "1", "--time", "0.05",
            "--out", str(tmp_path / "o"), "--goal", "14,14"]
    capsys.readouterr()
    line = _one_error_line(cli.main(argv), capsys.readouterr().err)
    assert line.startswith("cbf-ompl: error: empty: goal = [14.0, 14.0]")


@pytest.mark.parametrize(("seed", "runs", "scenes"), [("4294967295", "2", ["empty"]),
                                                       ("4294867293", "1", ["empty", "paper"])])
def test_bench_seed_range_is_checked_before_the_first_run(
    seed: str, runs: str, scenes: list[str], tmp_path: Path, capsys: Any
) -> None:
    argv = ["bench", *scenes, "--robot", "unicycle", "--planners", "rrt", "--runs", runs, "--time", "0.05",
            "--out", str(tmp_path / "o"), "--seed", seed]
    capsys.readouterr()
    line = _one_error_line(cli.main(argv), capsys.readouterr().err)
    assert f"seed = {seed}" in line and "2**32" in line
    assert not (tmp_path / "o").exists()
    from cbf_ompl.app.benchmark import check_seed_range

    with pytest.raises(ParameterError):
        check_seed_range(int(seed), int(runs), len(scenes))
    check_seed_range(2**32 - 2, 2, 1)


def test_jobs_are_capped_at_the_cpus(caplog: pytest.LogCaptureFixture) -> None:
    from cbf_ompl.app.benchmark import worker_count

    cpus = len(os.sched_getaffinity(0))
    with caplog.at_level(logging.WARNING, logger="cbf_ompl.app.benchmark"):
        assert worker_count(1000, 5000) == cpus
    assert f"--jobs 1000 capped at {cpus}" in caplog.text
    caplog.clear()
    assert worker_count(1000, 1) == 1
    assert worker_count(1, 10) == 1
    assert not caplog.text


def test_dead_dask_scheduler_leaves_no_empty_folders(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                      capsys: Any) -> None:
    from cbf_ompl.app import benchmark

    def dead(*args: Any, **kwargs: Any) -> None:
        raise CbfOmplError("cannot connect to the Dask scheduler at tcp://127.0.0.1:9: refused")

    monkeypatch.setattr(benchmark, "execute", dead)
    out = tmp_path / "o"
    with pytest.raises(CbfOmplError):
        benchmark.run_benchmark(["empty"], "unicycle", ["rrt"], 1, 0.05, out, dask_address="tcp://127.0.0.1:9",
                                plots=False, progress_bar=False)
    assert not out.exists()
    argv = ["bench", "empty", "--robot", "unicycle", "--planners", "rrt", "--runs", "1", "--time", "0.05",
            "--out", str(out), "--dask", "tcp://127.0.0.1:9", "-q"]
    capsys.readouterr()
    line = _one_error_line(cli.main(argv), capsys.readouterr().err)
    assert "Dask" in line
    assert not out.exists()
    # An existing output folder is kept (only what the bench made goes).
    out.mkdir()
    assert cli.main(argv) == cli.EXIT_ERROR
    assert out.is_dir() and not (out / "logs").exists()


def test_run_benchmark_checks_every_scene_before_the_first_run(tmp_path: Path) -> None:
    from cbf_ompl.app.benchmark import run_benchmark

    out = tmp_path / "o"
    with pytest.raises(SceneError) as info:
        run_benchmark(["empty", str(_di_scene(tmp_path))], "double-integrator", ["cbf-control-rrt"], 2, 0.3, out,
                      plots=False, progress_bar=False)
    assert info.value.field == "start_velocity" and "fast.toml" in str(info.value)
    assert not out.exists()
