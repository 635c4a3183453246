"""Moving obstacles (issue 25): solved runs, first solutions, path length and arrival time.

Every planner and robot on one moving scene, the same seeds, side by side in
one run (targets 1, 2 and 4 of issue 25). Each run plans for at most
``--time`` seconds and, unless ``--full`` is given, stops at its first exact
solution (what "solved within the budget" and "first solution" ask). Every
returned path is checked at its own times by the independent verifier
(``unsafe_states`` / ``unsafe_segments`` of :func:`cbf_ompl.app.plan.plan_once`).

Run from the repository root::

    python -B benchmarks/moving.py --scene corridor_crossing --seeds 10 --time 20
    python -B benchmarks/moving.py --scene spheres3d_moving --seeds 5 --time 20 --planners cbf-rrtstar,rrt
    python -B benchmarks/moving.py --scene corridor_crossing --seeds 10 --time 20 --control

``--control`` runs the control planners in the space-time control setup
(:data:`CONTROL_PLANNERS`: CBF-RRT* and oc.RRT with the CBF-QP propagator);
their paths are the reported ``oc.PathControl`` with each state's time.

Timings depend on the machine's load; say so when you quote them.
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import time
from typing import Any

DEFAULT_PLANNERS = "cbf-rrtstar,adaptive-cbf-rrtstar,rrt,rrtconnect"
DEFAULT_ROBOTS = "single-integrator,double-integrator,unicycle"
#: The planners of ``--control`` (the space-time control setup, docs/moving-ompl.md).
CONTROL_PLANNERS = "cbf-rrtstar-control,cbf-control-rrt"


def run_one(planner: str, robot_name: str, scene: Any, seed: int, budget: float, full: bool) -> dict[str, Any]:
    """One run's record (plus the wall time), stopping at the first exact solution unless ``full``."""
    from cbf_ompl.app.planners import build
    from cbf_ompl.app.plan import plan_once
    from cbf_ompl.robots import robot_for_scene

    robot = robot_for_scene(robot_name, scene)
    setup, obj = build(planner, scene, robot, seed=seed)
    pdef = setup.getProblemDefinition()

    def stop() -> bool:
        return not full and pdef.hasExactSolution()

    t0 = time.perf_counter()
    rec = plan_once(scene, robot, planner, budget, seed=seed, with_tree=False, built=(setup, obj), stop=stop).record
    rec["wall"] = time.perf_counter() - t0
    times = rec.get("times")
    rec["arrival"] = times[-1] if rec["solved"] and times else None
    for key in ("path", "planner_params", "versions", "robot_params"):
        rec.pop(key, None)
    return rec


def _median(values: list[float]) -> float | None:
    vals = [v for v in values if v is not None]
    return statistics.median(vals) if vals else None


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One line per (planner, robot): solved, unsafe, medians over solved runs."""
    out = []
    keys = sorted({(r["planner"], r["robot"]) for r in rows}, key=lambda k: (k[1], k[0]))
    for planner, robot in keys:
        mine = [r for r in rows if r["planner"] == planner and r["robot"] == robot]
        solved = [r for r in mine if r["solved"]]
        out.append({
            "planner": planner,
            "robot": robot,
            "solved": f"{len(solved)}/{len(mine)}",
            "unsafe_states": sum(int(r.get("unsafe_states") or 0) for r in mine),
            "unsafe_segments": sum(int(r.get("unsafe_segments") or 0) for r in mine),
            "median_first_solution_s": _median([r.get("first_solution_time") for r in solved]),
            # The run stops at its first exact solution in the problem definition: the time to the first
            # *reported* path (ours' first_solution_time is when the tree first reached the goal, and in a
            # moving scene's control setup that path may not replay: docs/moving-ompl.md).
            "median_solve_s": _median([r.get("time") for r in solved]),
            "median_length_m": _median([r.get("cost") for r in solved]),
            "median_arrival_s": _median([r.get("arrival") for r in solved]),
            "median_wall_s": _median([r["wall"] for r in mine]),
        })
    return out


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1 else f"{v:.2f}"
    return str(v)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="corridor_crossing")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--time", type=float, default=20.0)
    ap.add_argument("--planners", default=None, help=f"comma-separated (default {DEFAULT_PLANNERS})")
    ap.add_argument("--control", action="store_true", help=f"the control planners ({CONTROL_PLANNERS}) instead")
    ap.add_argument("--robots", default=DEFAULT_ROBOTS)
    ap.add_argument("--full", action="store_true", help="plan for the whole budget (final cost) instead of stopping at the first solution")
    ap.add_argument("--out", default=None, help="write every run and the summary as JSON")
    args = ap.parse_args(argv)
    if args.planners is None:
        args.planners = CONTROL_PLANNERS if args.control else DEFAULT_PLANNERS
    elif args.control:
        ap.error("--control and --planners exclude each other")
    logging.basicConfig(level=logging.WARNING)
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)

    from cbf_ompl.geometry.builtin_scenes import load_scene

    scene = load_scene(args.scene)
    rows = []
    for robot in args.robots.split(","):
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            for planner in args.planners.split(","):
                rec = run_one(planner, robot, scene, seed, args.time, args.full)
                rows.append(rec)
                print(f"{robot:18s} {planner:22s} seed {seed:3d}: solved={rec['solved']} "
                      f"first={_fmt(rec.get('first_solution_time'))} len={_fmt(rec.get('cost'))} "
                      f"arrival={_fmt(rec['arrival'])} unsafe={rec.get('unsafe_states')}/{rec.get('unsafe_segments')}",
                      flush=True)
    summary = summarise(rows)
    cols = list(summary[0])
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for line in summary:
        print("| " + " | ".join(_fmt(line[c]) for c in cols) + " |")
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            json.dump({"args": vars(args), "runs": rows, "summary": summary}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
