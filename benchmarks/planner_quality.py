"""Path cost against tree size for CBF-RRT, CBF-RRT* and Adaptive CBF-RRT*.

For each planner and seed, plans on a built-in scene for a fixed time budget
and reads the planner's own progress series (time, vertices, best cost,
sampled about every 50 ms). Prints one JSON line per run and a table of

- the median best cost once the tree has 200, 400 and 800 vertices (over the
  runs that have a solution by then; ``n`` says how many),
- the median vertex count and time at the first exact solution,
- the success rate within the budget.

Usage::

    python benchmarks/planner_quality.py --scene paper --robot unicycle \\
        --seeds 20 --time 30 --jobs 2
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from typing import Any

PLANNERS = {
    "CBF-RRT": {"rewire": False, "adaptive": False},
    "CBF-RRT*": {"rewire": True, "adaptive": False},
    "Adaptive CBF-RRT*": {"rewire": True, "adaptive": True},
}
MILESTONES = (200, 400, 800)


def run_one(args: tuple[str, str, str, int, float]) -> dict[str, Any]:
    scene_name, robot_name, planner_name, seed, budget = args
    from ompl import util as ou

    import cbf_ompl

    ou.setLogLevel(ou.LOG_ERROR)
    scene = cbf_ompl.load_scene(scene_name)
    robot = cbf_ompl.make_robot(robot_name)
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    planner = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot, **PLANNERS[planner_name])
    ss.setPlanner(planner)
    ou.RNG.setSeed(seed)
    ss.solve(budget)
    stats = planner.statistics()
    costs = {}
    for m in MILESTONES:
        at = [p for p in planner.progress if p["vertices"] >= m]
        costs[m] = at[0]["best_cost"] if at else None
    return {
        "planner": planner_name,
        "seed": seed,
        "vertices": stats["vertices"],
        "iterations": stats["iterations"],
        "first_solution_time": stats["first_solution_time"],
        "first_solution_vertices": stats["first_solution_vertices"],
        "best_cost": stats["best_cost"] if math.isfinite(stats["best_cost"]) else None,
        "cost_at": {str(m): (c if c is not None and math.isfinite(c) else None) for m, c in costs.items()},
    }


def _median(values: list[float]) -> str:
    return f"{statistics.median(values):.2f}" if values else "-"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="paper")
    ap.add_argument("--robot", default="unicycle")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--time", type=float, default=30.0)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    tasks = [(a.scene, a.robot, p, s, a.time) for p in PLANNERS for s in range(1, a.seeds + 1)]
    runs: list[dict[str, Any]] = []
    with ProcessPoolExecutor(a.jobs) as pool:
        for rec in pool.map(run_one, tasks):
            runs.append(rec)
            print(json.dumps(rec), flush=True)
    print(f"\nscene={a.scene} robot={a.robot} seeds={a.seeds} budget={a.time}s per run")
    head = "| planner | cost @200 (n) | cost @400 (n) | cost @800 (n) | vertices @1st sol | time @1st sol [s] | success |"
    print(head)
    print("|" + "---|" * 7)
    for p in PLANNERS:
        rs = [r for r in runs if r["planner"] == p]
        cells = []
        for m in MILESTONES:
            vals = [r["cost_at"][str(m)] for r in rs if r["cost_at"][str(m)] is not None]
            cells.append(f"{_median(vals)} ({len(vals)})")
        fv = [r["first_solution_vertices"] for r in rs if r["first_solution_vertices"] is not None]
        ft = [r["first_solution_time"] for r in rs if r["first_solution_time"] is not None]
        succ = sum(r["best_cost"] is not None for r in rs)
        print(f"| {p} | " + " | ".join(cells) + f" | {_median(fv)} | {_median(ft)} | {succ}/{len(rs)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
