"""Scene data shared by the moving-obstacle tests.

Used by test_motion, test_timed, test_verify_moving, test_moving_ompl and
test_moving_core: one 10 x 5 corridor, start left and goal right at
mid-height, and the obstacles the tests put in it. :func:`corridor` returns
a fresh copy, so a test may change what it gets.
"""

from __future__ import annotations

import copy
from typing import Any

__all__ = ["CORRIDOR", "PACING_CIRCLE", "RISING_CIRCLE", "STATIC_CIRCLE", "corridor"]

#: The problem: bounds, start, goal and radii (no obstacles).
CORRIDOR: dict[str, Any] = {
    "bounds": [[0, 10], [0, 5]],
    "start": [0.5, 2.5],
    "goal": [9.5, 2.5],
    "goal_radius": 0.5,
    "robot_radius": 0.2,
}
#: Rises at 0.5 m/s from (5, 1): its centre crosses the corridor's centre line (y = 2.5) at t = 3.
RISING_CIRCLE: dict[str, Any] = {"kind": "circle", "center": [5, 1], "radius": 0.5, "velocity": [0, 0.5]}
#: On waypoints (3, 4) -> (3, 1) -> (3, 4) at t = 0, 4, 8; it holds (3, 4) after.
PACING_CIRCLE: dict[str, Any] = {"kind": "circle", "radius": 0.4, "path": [[0, 3, 4], [4, 3, 1], [8, 3, 4]]}
#: Does not move.
STATIC_CIRCLE: dict[str, Any] = {"kind": "circle", "center": [7, 2.5], "radius": 0.3}


def corridor(*obstacles: dict[str, Any], **keys: Any) -> dict[str, Any]:
    """The corridor's scene data with these obstacles, deep-copied.

    ``keys`` add top-level keys (``name``) or replace the corridor's.
    """
    return copy.deepcopy({**CORRIDOR, **keys, "obstacles": list(obstacles)})
