"""The recipes of the built-in moving scenes ``corridor_crossing`` and ``spheres3d_moving``.

The files in ``cbf_ompl/geometry/scenes/`` were written by :func:`write_all`
and committed; ``tests/test_moving_pictures.py`` regenerates the text and
compares, so a file and its recipe cannot drift apart. To regenerate after
changing a recipe::

    python -c "import sys; sys.path.insert(0, 'tests'); from scene_recipes_moving import write_all; write_all()"

The recipes build plain file entries (the ``velocity`` / ``path`` keys of
docs/moving.md), so they also show the file format. No randomness.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from scene_recipes_3d import Recipes, recipe_text, write_recipes

__all__ = ["RECIPES", "corridor_crossing", "scene_text", "spheres3d_moving", "sweep", "write_all"]

#: Waypoint paths run this long [s]; an obstacle holds its last waypoint after it.
HORIZON = 60.0

CORRIDOR_HEADER = """\
# corridor_crossing: a 16 x 4 corridor crossed by four moving obstacles.
#
# Written by corridor_crossing() in tests/scene_recipes_moving.py (no
# randomness; tests/test_moving_pictures.py checks that this file matches
# it). A circle, a box and a second circle sweep up and down across the
# corridor on waypoint paths (0.6, 0.55 and 0.8 m/s, back and forth until
# t = 60 s, then held), and an ellipse drifts through it at a constant
# velocity (0.49 m/s), entering above and leaving below. Each obstacle's
# center is its place at t = 0. At t = 0 the straight line from the start
# (left) to the goal (right) is free, but a robot driving it at 1 m/s
# meets all four obstacles on the way: planned as if standing still, it
# collides. Waiting or passing behind them, it gets through.
"""

SPHERES_HEADER = """\
# spheres3d_moving: a 12 x 8 x 6 box with five moving spheres and a static column.
#
# Written by spheres3d_moving() in tests/scene_recipes_moving.py (no
# randomness; tests/test_moving_pictures.py checks that this file matches
# it). Four spheres move on waypoint paths (up and down, side to side, a
# square around the column, a diagonal; 0.4 to 0.7 m/s, back and forth
# until t = 60 s, then held) and one drifts at a constant velocity; a
# floor-to-ceiling column stands in the middle. Each obstacle's center is
# its place at t = 0. The start is low in one corner, the goal high in the
# opposite one.
"""


def _r(v: float) -> float:
    return round(float(v), 3)


def sweep(a: list[float], b: list[float], speed: float, t_at_a: float) -> list[list[float]]:
    """Waypoints ``[t, *point]`` of a back-and-forth sweep between ``a`` and ``b`` at ``speed``.

    The obstacle is at ``a`` at time ``t_at_a`` (any time; the sweep is
    periodic) and heading to ``b``. The first waypoint is the place at
    ``t = 0``, the others the turning points up to :data:`HORIZON`.
    """
    dist = sum((x - y) ** 2 for x, y in zip(a, b, strict=True)) ** 0.5
    leg = dist / speed
    # The turning point at or before t = 0, and which end it is.
    k = (0.0 - t_at_a) // leg
    t_turn = t_at_a + k * leg
    at_a = int(k) % 2 == 0
    src, dst = (a, b) if at_a else (b, a)
    frac = (0.0 - t_turn) / leg
    now = [s + frac * (d - s) for s, d in zip(src, dst, strict=True)]
    points = [[0.0, *(_r(v) for v in now)]]
    t, end = t_turn + leg, dst
    while t <= HORIZON:
        points.append([_r(t), *(_r(v) for v in end)])
        end = a if end is b else b
        t += leg
    return points


def _loop(corners: list[list[float]], speed: float) -> list[list[float]]:
    """Waypoints of a closed polygon driven at ``speed`` from its first corner at t = 0, until :data:`HORIZON`."""
    points = [[0.0, *corners[0]]]
    t, i = 0.0, 0
    while True:
        a, b = corners[i % len(corners)], corners[(i + 1) % len(corners)]
        t += sum((x - y) ** 2 for x, y in zip(a, b, strict=True)) ** 0.5 / speed
        if t > HORIZON:
            return points
        points.append([_r(t), *b])
        i += 1


def corridor_crossing() -> dict[str, Any]:
    """The ``corridor_crossing`` scene's file entries."""
    return {
        "name": "corridor_crossing",
        "bounds": [[0.0, 16.0], [0.0, 4.0]],
        "robot_radius": 0.2,
        "start": [1.0, 2.0],
        "start_yaw": 0.0,
        "start_velocity": [0.0, 0.0],
        "goal": [15.0, 2.0],
        "goal_radius": 0.5,
        "obstacles": [
            # On the centre line when a robot driving it at 1 m/s from the start is there.
            {"kind": "circle", "radius": 0.45, "path": sweep([4.0, 0.65], [4.0, 3.35], 0.6, 0.75)},
            {"kind": "box", "size": [0.8, 0.8], "path": sweep([7.5, 0.6], [7.5, 3.4], 0.55, 3.955)},
            {"kind": "ellipse", "center": [11.5, 6.0], "semi_axes": [0.8, 0.35], "angle_deg": 60.0,
             "velocity": [-0.2, -0.45]},
            {"kind": "circle", "radius": 0.4, "path": sweep([13.0, 0.6], [13.0, 3.4], 0.8, 10.25)},
        ],
    }


def spheres3d_moving() -> dict[str, Any]:
    """The ``spheres3d_moving`` scene's file entries."""
    return {
        "name": "spheres3d_moving",
        "bounds": [[0.0, 12.0], [0.0, 8.0], [0.0, 6.0]],
        "robot_radius": 0.25,
        "start": [1.0, 1.0, 1.0],
        "goal": [11.0, 7.0, 5.0],
        "goal_radius": 0.5,
        "start_yaw": 0.0,
        "start_velocity": [0.0, 0.0, 0.0],
        "obstacles": [
            {"kind": "cylinder", "center": [6.0, 4.0, 3.0], "radius": 0.5, "length": 6.0},
            {"kind": "sphere", "radius": 0.6, "path": sweep([1.8, 4.5, 0.8], [1.8, 4.5, 5.2], 0.5, 2.0)},
            {"kind": "sphere", "radius": 0.6, "path": sweep([4.5, 0.8, 4.0], [4.5, 7.2, 4.0], 0.6, 5.0)},
            {"kind": "sphere", "radius": 0.8,
             "path": _loop([[8.5, 1.5, 2.5], [8.5, 6.5, 2.5], [3.5, 6.5, 2.5], [3.5, 1.5, 2.5]], 0.4)},
            {"kind": "sphere", "radius": 0.5, "center": [11.0, 3.0, 5.2], "velocity": [-0.3, 0.05, 0.0]},
            {"kind": "sphere", "radius": 0.5, "path": sweep([10.3, 1.0, 4.0], [10.3, 7.0, 1.0], 0.7, 0.0)},
        ],
    }


RECIPES: Recipes = {
    "corridor_crossing": (corridor_crossing, CORRIDOR_HEADER),
    "spheres3d_moving": (spheres3d_moving, SPHERES_HEADER),
}


def scene_text(name: str) -> str:
    """The text the recipe of built-in moving scene ``name`` writes."""
    return recipe_text(RECIPES, name)


def write_all() -> list[Path]:
    """Write every moving scene file from its recipe."""
    return write_recipes(RECIPES)
