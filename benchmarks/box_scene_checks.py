"""Two checks of the box shape in whole runs, one line each (DEVELOPERS.md, "Boxes and cylinders").

1. ``agreement``: exact steering of the double integrator, the native core
   against the numpy reference (``native=False``), on a 10 m 2-D scene with
   two rotated boxes and a circle, 20 random pairs; the same with circles in
   the boxes' places, with the boxes 100 m away, and without them. Counts
   the pairs whose statuses differ and the runs that are not bit-equal.
2. ``plan``: CBF-RRT*, Adaptive CBF-RRT* and og.RRTstar on that scene for
   the three robots (``--time`` seconds, ``seed_ompl(3)``): solved, OMPL's
   ``path.check()``, and the smallest clearance beyond the robot radius of
   the path's states and chords (200 points per segment) by the boxes' and
   circle's exact ``distance``.

Usage::

    python benchmarks/box_scene_checks.py [--time 2]
"""

from __future__ import annotations

import argparse
import copy
import json
from typing import Any

import numpy as np
from ompl import geometric as og
from ompl import util as ou

from cbf_ompl import CBFRRTstar
from cbf_ompl.geometry.scene import Scene
from cbf_ompl.ompl_edge.setups import make_geometric_setup, seed_ompl
from cbf_ompl.robots import make_robot
from cbf_ompl.steering import ExactSteering

SCENE: dict[str, Any] = {
    "name": "boxes",
    "bounds": [[0.0, 10.0], [0.0, 10.0]],
    "start": [1.0, 1.0],
    "goal": [9.0, 9.0],
    "goal_radius": 0.5,
    "robot_radius": 0.3,
    "obstacles": [
        {"kind": "box", "center": [5.0, 5.0], "size": [4.0, 1.0], "angle_deg": 45.0},
        {"kind": "circle", "center": [3.0, 7.0], "radius": 1.0},
        {"kind": "box", "center": [7.0, 3.0], "size": [1.0, 3.0]},
    ],
}


def variants() -> dict[str, dict[str, Any]]:
    out = {"boxes": SCENE}
    far = copy.deepcopy(SCENE)
    for ob in far["obstacles"]:
        if ob["kind"] == "box":
            ob["center"] = [ob["center"][0] + 100.0, ob["center"][1] + 100.0]
    out["boxes 100 m away"] = far
    circles = copy.deepcopy(SCENE)
    circles["obstacles"] = [
        {"kind": "circle", "center": ob["center"], "radius": 1.0} if ob["kind"] == "box" else ob
        for ob in circles["obstacles"]
    ]
    out["circles in the boxes' places"] = circles
    out["no boxes"] = dict(SCENE, obstacles=[ob for ob in SCENE["obstacles"] if ob["kind"] != "box"])
    return out


def agreement(data: dict[str, Any], n: int = 20) -> dict[str, int]:
    scene = Scene.from_dict(data)
    robot = make_robot("double-integrator")
    rng = np.random.default_rng(5)
    free: list[np.ndarray] = []
    while len(free) < 2 * n:
        p = rng.uniform(0.5, 9.5, 2)
        if scene.barriers().is_safe(p[None])[0]:
            free.append(p)
    starts, targets = np.zeros((n, robot.state_dim)), np.zeros((n, robot.state_dim))
    starts[:, 0:2], targets[:, 0:2] = free[:n], free[n:]  # positions first, zero velocity
    ref = ExactSteering(robot, scene.barriers(), max_steps=200, native=False).steer(starts, targets)
    core = ExactSteering(robot, scene.barriers(), max_steps=200).steer(starts, targets)
    unequal = 0
    for i in range(n):
        a, b = ref.trajectory(i).states, core.trajectory(i).states
        unequal += int(a.shape != b.shape or bool(np.any(a != b)))
    return {"status_differs": int((ref.status != core.status).sum()), "not_bit_equal": unequal, "pairs": n}


def plan(robot_name: str, planner_name: str, seconds: float) -> dict[str, Any]:
    scene = Scene.from_dict(SCENE)
    robot = make_robot(robot_name)
    seed_ompl(3)
    ss = make_geometric_setup(scene, robot)
    si = ss.getSpaceInformation()
    if planner_name == "og.RRTstar":
        planner = og.RRTstar(si)
    else:
        planner = CBFRRTstar(si, scene, robot, adaptive=planner_name == "adaptive-cbf-rrtstar")
    ss.setPlanner(planner)
    solved = bool(ss.solve(seconds))
    path = ss.getSolutionPath()
    pts = np.array([robot.position_ompl(path.getState(i)) for i in range(path.getStateCount())])
    s = np.linspace(0.0, 1.0, 200)[:, None]
    dense = np.vstack([pts[i] + s * (pts[i + 1] - pts[i]) for i in range(len(pts) - 1)] or [pts])
    clearance = min(float(ob.distance(dense).min()) for ob in scene.obstacles) - scene.robot_radius
    return {"robot": robot_name, "planner": planner_name, "solved": solved, "exact": ss.haveExactSolutionPath(),
            "path_check": bool(path.check()), "min_clearance_beyond_r": clearance, "states": len(pts)}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time", type=float, default=2.0)
    args = parser.parse_args(argv)
    ou.setLogLevel(ou.LOG_ERROR)
    for label, data in variants().items():
        print(json.dumps({"check": "agreement", "scene": label, **agreement(data)}), flush=True)
    for robot in ("single-integrator", "unicycle", "double-integrator"):
        for planner in ("cbf-rrtstar", "adaptive-cbf-rrtstar", "og.RRTstar"):
            print(json.dumps({"check": "plan", **plan(robot, planner, args.time)}), flush=True)


if __name__ == "__main__":
    main()
