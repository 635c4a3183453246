"""The built-in scenes: they load, pose well-formed problems, and the seeded one is reproducible.

``ellipses.toml`` was generated once by :func:`generate_ellipses` below (seed
7) and committed; :func:`test_ellipses_scene_matches_its_generator`
regenerates it and compares, so the file and its recipe cannot drift apart.
To regenerate the file after changing the recipe::

    python -c "from tests.test_scenes_builtin import write_ellipses; write_ellipses()"
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from cbf_ompl.robots import make_robot
from cbf_ompl.geometry.builtin_scenes import builtin_scene_names, builtin_scene_path, load_scene
from cbf_ompl.geometry.shapes.ellipse import Ellipse
from cbf_ompl.geometry.scene import Scene

REQUIRED = {"paper", "ellipses", "narrow", "bugtrap", "double_integrator"}
ELLIPSES_SEED = 7
ELLIPSES_HEADER = """\
# ellipses: a cluttered 12 x 12 field of randomly placed and oriented ellipses.
#
# Generated once with numpy's default_rng(7) by generate_ellipses() in
# tests/test_scenes_builtin.py (which checks that this file matches it):
# 18 ellipses with semi-axes a in [0.35, 1.0], b in [0.15, 0.45] and a
# uniform orientation, kept only if their inflated bounding circles stay
# 0.45 apart and 1.3 away from the start and the goal centre. Start and goal
# sit in opposite corners; the straight line between them is blocked.
"""


def generate_ellipses(seed: int = ELLIPSES_SEED) -> Scene:
    """The ``ellipses`` scene from its seeded recipe (values rounded to 2 decimals)."""
    rng = np.random.default_rng(seed)
    robot_radius = 0.15
    start, goal = (0.8, 0.8), (11.2, 11.2)
    obstacles: list[Ellipse] = []
    discs: list[tuple[float, float, float]] = []
    tries = 0
    while len(obstacles) < 18 and tries < 20000:
        tries += 1
        cx, cy = (round(float(v), 2) for v in rng.uniform(0.8, 11.2, 2))
        a = round(float(rng.uniform(0.35, 1.0)), 2)
        b = round(float(rng.uniform(0.15, 0.45)), 2)
        ang = round(float(rng.uniform(0.0, 180.0)), 1)
        r = a + robot_radius
        if any(math.hypot(cx - x, cy - y) < r + rr + 0.45 for x, y, rr in discs):
            continue
        if min(math.hypot(cx - p[0], cy - p[1]) for p in (start, goal)) < r + 1.3:
            continue
        discs.append((cx, cy, r))
        obstacles.append(Ellipse.ellipse((cx, cy), (a, b), ang))
    return Scene(
        bounds=((0.0, 12.0), (0.0, 12.0)),
        obstacles=tuple(obstacles),
        robot_radius=robot_radius,
        start=start,
        goal=goal,
        goal_radius=0.4,
        name="ellipses",
    )


def write_ellipses(path: Path | None = None) -> Path:
    """Write the generated ``ellipses`` scene with its comment header."""
    path = path or Path(__file__).resolve().parents[1] / "cbf_ompl" / "geometry" / "scenes" / "ellipses.toml"
    path.write_text(ELLIPSES_HEADER + generate_ellipses().to_toml(), encoding="utf-8")
    return path


def test_required_scenes_are_built_in() -> None:
    assert REQUIRED <= set(builtin_scene_names())


@pytest.mark.parametrize("name", sorted(REQUIRED))
def test_scene_loads_documented_and_well_formed(name: str) -> None:
    text = builtin_scene_path(name).read_text(encoding="utf-8")
    assert text.startswith(f"# {name}:"), "each scene file starts with a comment header naming it"
    scene = load_scene(name)
    assert scene.name == name
    robots = ["double-integrator"] if name == "double_integrator" else ["unicycle", "single-integrator"]
    for robot in robots:
        scene.check_problem(make_robot(robot).state_dim)


def test_ellipses_scene_matches_its_generator() -> None:
    generated = generate_ellipses()
    assert len(generated.obstacles) == 18
    assert load_scene("ellipses") == generated


def test_ellipses_straight_line_is_blocked() -> None:
    scene = load_scene("ellipses")
    assert not bool(scene.segment_free(np.array([scene.start_xy]), np.array([scene.goal]))[0])


def test_bugtrap_start_is_trapped() -> None:
    # Every straight ray from the start towards the goal's half-plane hits a
    # wall: the only way out is through the cup's opening, away from the goal.
    scene = load_scene("bugtrap")
    sx, sy = scene.start_xy
    angles = np.linspace(-math.pi / 2, math.pi / 2, 181)
    ends = np.column_stack([sx + 20 * np.cos(angles), sy + 20 * np.sin(angles)])
    starts = np.repeat(np.array([[sx, sy]]), len(ends), axis=0)
    assert not scene.segment_free(starts, ends).any()


@pytest.mark.parametrize(("name", "robot"), [("bugtrap", "single-integrator"), ("double_integrator", "double-integrator")])
def test_stock_planner_solves_scene(name: str, robot: str) -> None:
    from cbf_ompl.app.plan import plan_once

    rec = plan_once(load_scene(name), make_robot(robot), "rrt", 2.0, seed=1, with_tree=False).record
    assert rec["solved"], rec["status"]
    assert rec["unsafe_states"] == 0


# ------------------------------------------------------------------ 3-D scenes

SCENES_3D = ("columns3d", "shelves3d")


@pytest.mark.parametrize("name", SCENES_3D)
def test_3d_scene_matches_its_recipe(name: str) -> None:
    from scene_recipes_3d import scene_text

    assert builtin_scene_path(name).read_text(encoding="utf-8") == scene_text(name), (
        f"{name}.toml differs from its recipe; regenerate with tests/scene_recipes_3d.py:write_all"
    )


@pytest.mark.parametrize("name", SCENES_3D)
def test_3d_scene_loads_with_free_start_and_goal_for_every_robot(name: str) -> None:
    assert name in builtin_scene_names()
    scene = load_scene(name)
    assert scene.name == name and scene.dim == 3
    for robot in ("single-integrator", "unicycle", "double-integrator"):
        scene.check_problem(make_robot(robot, dim=3).state_dim)
    # Free by the independent distances too: the robot ball clears every bare shape.
    for point in (scene.start, scene.goal):
        clearance = min(float(ob.distance(np.array([point]))[0]) for ob in scene.obstacles)
        assert clearance > scene.robot_radius, (name, point, clearance)


def test_columns3d_has_25_mixed_obstacles_and_a_blocked_straight_line() -> None:
    scene = load_scene("columns3d")
    kinds = [ob.kind for ob in scene.obstacles]
    assert len(kinds) >= 25
    assert set(kinds) == {"cylinder", "sphere", "ellipsoid", "box"}
    assert not bool(scene.segment_free(np.array([scene.start]), np.array([scene.goal]))[0])


def test_shelves3d_is_boxes_some_rotated() -> None:
    scene = load_scene("shelves3d")
    boxes = [ob for ob in scene.obstacles if ob.kind == "box"]
    assert len(boxes) >= 20
    assert any(any(ob.to_entry().get("rpy_deg", [0.0, 0.0, 0.0])) for ob in boxes)


def test_scenes_command_lists_the_3d_scenes_with_three_ranges(capsys: pytest.CaptureFixture[str]) -> None:
    from cbf_ompl.app import cli

    assert cli.main(["scenes"]) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    assert re.fullmatch(r"columns3d\s+28 obstacles\s+x \[0, 24\]\s+y \[0, 12\]\s+z \[0, 6\]", lines["columns3d"])
    assert re.fullmatch(r"shelves3d\s+\d+ obstacles\s+x \[0, 20\]\s+y \[0, 8\]\s+z \[0, 5\]", lines["shelves3d"])
    # The 2-D lines keep their two ranges, and the columns line up.
    assert re.fullmatch(r"paper\s+8 obstacles\s+x \[-1, 16\]\s+y \[-1, 16\]", lines["paper"])
    assert lines["paper"].index("y [") == lines["columns3d"].index("y [")
