r"""Issue 23 target 1: CBF-RRT* on a 3-D scene of mixed obstacles, side by side with og.RRTstar in one run.

For each robot (double and single integrator by default) and planner
(``cbf-rrtstar`` and OMPL's ``rrtstar`` by default) plans ``--time`` seconds
(10 s: the target's "cost after 10 s") for seeds ``1..--seeds`` on the scene
(a built-in name or a scene file; default the built-in ``columns3d``: 28
cylinders, spheres, rotated ellipsoids and rotated boxes in a 24 x 12 x 6 m
hall) through :func:`cbf_ompl.app.plan.plan_once`, and checks every returned path
with the independent verifier (:func:`cbf_ompl.app.verify.verify_path`:
exact distances to the bare shapes, every state and every segment). Prints
one JSON line per run and a markdown table of the means per robot and
planner: vertices per second (tree vertices over planning time), the cost
after ``--time`` seconds (reference-point arc length), the solved runs, and
the unsafe states and segments summed over the runs::

    nice -n 10 python benchmarks/scene3d.py --time 10 --seeds 3

Targets (issue 23): double integrator >= 1,500 vertices/s, single integrator
>= 4,000; cost within 10 % of og.RRTstar's for both; 0 unsafe.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

import numpy as np

from cbf_ompl.app.plan import plan_once
from cbf_ompl.robots import robot_for_scene
from cbf_ompl.app.verify import verify_path
from cbf_ompl.geometry.builtin_scenes import load_scene

_DEFAULT_SCENE = "columns3d"


def run(scene_arg: str, robot_name: str, planner: str, seconds: float, seed: int) -> dict[str, Any]:
    """One timed run: its record's numbers and the verifier's count on its path."""
    scene = load_scene(scene_arg)
    robot = robot_for_scene(robot_name, scene)
    result = plan_once(scene, robot, planner, seconds, seed, with_tree=False)
    rec = result.record
    report = verify_path(result.path, scene, robot) if len(result.path) else None
    elapsed = float(rec["time"])
    vertices = rec["vertices"]
    return {
        "robot": robot_name,
        "planner": planner,
        "seed": seed,
        "dim": scene.dim,
        "obstacles": len(scene.obstacles),
        "time": elapsed,
        "vertices": vertices,
        "vertices_per_s": (vertices / elapsed) if vertices is not None and elapsed > 0 else None,
        "solved": bool(rec["solved"]),
        "cost": rec["cost"] if rec["solved"] else None,
        "unsafe_states": 0 if report is None else report.unsafe_states,
        "unsafe_segments": 0 if report is None else report.unsafe_segments,
        "min_clearance": None if report is None else report.min_clearance,
    }


def _mean(values: list[Any]) -> float | None:
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    return float(np.mean(v)) if v else None


def table(rows: list[dict[str, Any]], robots: list[str], planners: list[str]) -> list[str]:
    """The markdown table of means per robot and planner."""
    out = [
        "| robot | planner | vertices/s | cost after the limit [m] | solved | unsafe states | unsafe segments |",
        "|---|---|---|---|---|---|---|",
    ]
    for robot in robots:
        for planner in planners:
            rs = [r for r in rows if r["robot"] == robot and r["planner"] == planner]
            vps, cost = _mean([r["vertices_per_s"] for r in rs]), _mean([r["cost"] for r in rs])
            out.append(
                f"| {robot} | {planner} | {'-' if vps is None else f'{vps:,.0f}'} | "
                f"{'-' if cost is None else f'{cost:.2f}'} | {sum(r['solved'] for r in rs)}/{len(rs)} | "
                f"{sum(r['unsafe_states'] for r in rs)} | {sum(r['unsafe_segments'] for r in rs)} |"
            )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scene", default=_DEFAULT_SCENE, help="a built-in 3-D scene name or a scene file")
    parser.add_argument("--robots", default="double-integrator,single-integrator")
    parser.add_argument("--planners", default="cbf-rrtstar,rrtstar")
    parser.add_argument("--time", type=float, default=10.0, help="planning time per run [s]")
    parser.add_argument("--seeds", type=int, default=1)
    args = parser.parse_args(argv)
    robots, planners = args.robots.split(","), args.planners.split(",")
    rows = []
    for robot in robots:
        for planner in planners:
            for seed in range(1, args.seeds + 1):
                row = run(args.scene, robot, planner, args.time, seed)
                rows.append(row)
                print(json.dumps(row), flush=True)
    print("\n".join(table(rows, robots, planners)))
    unsafe = sum(r["unsafe_states"] + r["unsafe_segments"] for r in rows)
    return 1 if unsafe else 0


if __name__ == "__main__":
    sys.exit(main())
