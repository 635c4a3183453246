"""The double integrator's HOCBF class-K gains: best cost, vertices and safety per gain, iteration-limited.

Issue 24 target 2 on the double integrator: with ``alpha1 = alpha2 = 1``
(the paper's gains) the robot brakes far from obstacles, so the tree grows
slowly and its paths round corners widely. This sweep runs Adaptive CBF-RRT*
and CBF-RRT* for ``--iterations`` iterations (``max_iterations``: the result
does not depend on the machine's load) per scene, gain pair and seed, and
checks every returned path with the independent verifier
(:func:`cbf_ompl.app.verify.verify_path`). One JSON line per run, then one
per (planner, scene, gains) with the median cost and vertices per iteration.

The seeds (default 101-105) are tuning seeds, not the 1-5 of the final
target-2 measurement, so the chosen default is not fitted to that test.

Usage::

    nice -n 10 python -B benchmarks/di_gains.py --iterations 4000
    nice -n 10 python -B benchmarks/di_gains.py --gains 1,1 3,3 --scenes clutter
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from typing import Any

import numpy as np

SCENES = ("paper", "clutter", "ellipses")
GAINS = ("1,1", "2,2", "3,3", "5,5", "3,1")
PLANNERS = {"adaptive": True, "cbfrrtstar": False}


def run(scene_name: str, adaptive: bool, a1: float, a2: float, seed: int, iterations: int) -> dict[str, Any]:
    """One run: best cost, vertices and the verifier's counts on the returned path."""
    import cbf_ompl
    from cbf_ompl.app.verify import verify_path
    from cbf_ompl.ompl_edge.setups import seed_ompl
    from cbf_ompl.robots import robot_for_scene

    scene = cbf_ompl.load_scene(scene_name)
    robot = robot_for_scene("double-integrator", scene)
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    p = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot, adaptive=adaptive,
                            alpha1=a1, alpha2=a2, max_iterations=iterations)
    ss.setPlanner(p)
    seed_ompl(seed)
    t0 = time.process_time()
    ss.solve(1e6)
    cpu = time.process_time() - t0
    rec: dict[str, Any] = {"scene": scene_name, "adaptive": adaptive, "alpha1": a1, "alpha2": a2, "seed": seed,
                           "iterations": p.iterations, "vertices": p.vertices, "cpu_s": round(cpu, 2)}
    if ss.getProblemDefinition().hasExactSolution():
        path = ss.getSolutionPath()
        rec["cost"] = float(path.cost(ss.getOptimizationObjective()).value())
        q = np.array([robot.state_from_ompl(path.getState(i)) for i in range(path.getStateCount())])
        report = verify_path(q, scene, robot)
        rec["unsafe_states"], rec["unsafe_segments"] = report.unsafe_states, report.unsafe_segments
        rec["check"] = bool(path.check())
    else:
        rec["cost"] = math.inf
    return rec


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=4000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[101, 102, 103, 104, 105])
    ap.add_argument("--scenes", nargs="+", default=list(SCENES))
    ap.add_argument("--gains", nargs="+", default=list(GAINS), help="alpha1,alpha2 pairs")
    ap.add_argument("--planners", nargs="+", default=list(PLANNERS), choices=list(PLANNERS))
    args = ap.parse_args(argv)
    for planner in args.planners:
        for scene in args.scenes:
            for pair in args.gains:
                a1, a2 = (float(x) for x in pair.split(","))
                rows = [run(scene, PLANNERS[planner], a1, a2, s, args.iterations) for s in args.seeds]
                for r in rows:
                    print(json.dumps({"measure": "run", "planner": planner, **r}), flush=True)
                costs = [r["cost"] for r in rows]
                print(json.dumps({
                    "measure": "median", "planner": planner, "scene": scene, "alpha1": a1, "alpha2": a2,
                    "iterations": args.iterations, "seeds": len(rows), "median_cost": statistics.median(costs),
                    "solved": sum(math.isfinite(c) for c in costs),
                    "vertices_per_iteration": statistics.median(r["vertices"] / max(1, r["iterations"]) for r in rows),
                    "unsafe": sum(r.get("unsafe_states", 0) + r.get("unsafe_segments", 0) for r in rows),
                    "checks_failed": sum(not r.get("check", True) for r in rows),
                    "cpu_s": round(sum(r["cpu_s"] for r in rows), 1),
                    "cpu_ms_per_iteration": round(
                        1e3 * sum(r["cpu_s"] for r in rows) / max(1, sum(r["iterations"] for r in rows)), 3
                    ),
                }), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
