"""Issue 24 targets 1 and 2: anytime quality side by side with og.RRTstar in one run, one JSON line each.

Target 1 (``time_to_cost``): per seed, og.RRTstar runs ``--rrt-time`` seconds
on the ``paper`` scene; its best cost C sets the target 1.1 C. Then og.RRTstar
and our planner each run afresh on the same problem with the objective's
cost threshold set to 1.1 C (``setCostThreshold``: both stop as soon as
their path meets it), at most ``--limit`` seconds; the time is OMPL's
``getLastPlanComputationTime``. Every seed is listed, then the median of
both times and of the ratio ours / og.RRTstar (a seed where ours misses the
target counts as an infinite ratio).

Target 2 (``cost_after``): per scene (``paper`` and two other built-in
scenes), robot (single integrator, unicycle, double integrator) and seed,
og.RRTstar and ours each run ``--time`` seconds; the line gives both costs
and their ratio, then the median ratio per scene and robot.

``--targets ablation``: on ``paper``, iteration-limited (``--iterations``,
so the machine's load does not matter), the best cost and the distance of
the path's end from the goal centre with informed sampling and the cut goal
edge off, one at a time and both (:data:`VARIANTS`).

Ours is Adaptive CBF-RRT* with its defaults; ``--set key=value`` (repeated)
changes a parameter (e.g. ``--set informed_fraction=0 --set
goal_edge_cut=0`` for the behaviour before issue 24), and ``--label`` names
the variant in the output. Seeds go through OMPL's RNG (``seed_ompl``).

Usage::

    nice -n 10 python benchmarks/anytime.py                  # 10 seeds, 30 s reference, 10 s runs (long)
    nice -n 10 python benchmarks/anytime.py --quick          # 3 seeds, 5 s reference, 2 s runs
    nice -n 10 python benchmarks/anytime.py --targets 2 --seeds 5 --time 10
    nice -n 10 python benchmarks/anytime.py --targets ablation --seeds 3 --iterations 2000
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from typing import Any

#: Target 2's scenes: the paper's and two other built-in 2-D scenes.
SCENES = ("paper", "clutter", "ellipses")
ROBOTS = ("single-integrator", "unicycle", "double-integrator")


def emit(**rec: Any) -> None:
    print(json.dumps(rec), flush=True)


def _value(text: str) -> Any:
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def _setup(scene_name: str, robot_name: str, planner: str, params: dict[str, Any]) -> tuple[Any, Any]:
    """A fresh setup with og.RRTstar (``planner == "rrtstar"``) or Adaptive CBF-RRT*."""
    from ompl import geometric as og

    import cbf_ompl
    from cbf_ompl.robots import robot_for_scene

    scene = cbf_ompl.load_scene(scene_name)
    robot = robot_for_scene(robot_name, scene)
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    si = ss.getSpaceInformation()
    p = og.RRTstar(si) if planner == "rrtstar" else cbf_ompl.CBFRRTstar(si, scene, robot, adaptive=True, **params)
    ss.setPlanner(p)
    return ss, p


def _solve(ss: Any, seconds: float, seed: int, threshold: float | None = None) -> tuple[float, float]:
    """Solve for at most ``seconds``: (OMPL's computation time [s], the solution's cost or inf)."""
    from ompl import base as ob

    from cbf_ompl.ompl_edge.setups import seed_ompl

    obj = ss.getOptimizationObjective()
    if threshold is not None:
        obj.setCostThreshold(ob.Cost(threshold))
    seed_ompl(seed)
    ss.solve(seconds)
    pdef = ss.getProblemDefinition()
    cost = ss.getSolutionPath().cost(obj).value() if pdef.hasExactSolution() else math.inf
    return float(ss.getLastPlanComputationTime()), float(cost)


def _median(values: list[float]) -> float | None:
    if not values:
        return None
    m = statistics.median(values)
    return None if math.isinf(m) else m


def time_to_cost(args: argparse.Namespace, params: dict[str, Any]) -> None:
    """Target 1 on ``paper`` (see the module docstring)."""
    rows: list[dict[str, Any]] = []
    for seed in range(1, args.seeds + 1):
        ss, _ = _setup("paper", args.robot, "rrtstar", {})
        _, best = _solve(ss, args.rrt_time, seed)
        if math.isinf(best):
            emit(measure="time_to_cost", seed=seed, error="og.RRTstar found no solution")
            continue
        target = 1.1 * best
        rec: dict[str, Any] = {"measure": "time_to_cost", "label": args.label, "robot": args.robot, "seed": seed,
                               "rrtstar_best": best, "target": target}
        for name in ("rrtstar", "ours"):
            ss, p = _setup("paper", args.robot, name, params)
            t, cost = _solve(ss, args.limit, seed, threshold=target)
            met = cost <= target
            rec[f"{name}_time"] = t if met else None
            rec[f"{name}_cost"] = cost
            if name == "ours":
                rec["ours_first_solution"] = p.first_solution_time
                rec["ours_informed_samples"] = p.statistics().get("informed_samples")
        t_r, t_o = rec["rrtstar_time"], rec["ours_time"]
        rec["ratio"] = None if t_r is None or t_o is None or t_r <= 0 else t_o / t_r
        emit(**rec)
        rows.append(rec)
    ratios = [math.inf if r["ratio"] is None else r["ratio"] for r in rows]
    emit(
        measure="time_to_cost_median",
        label=args.label,
        robot=args.robot,
        seeds=len(rows),
        rrtstar_time=_median([r["rrtstar_time"] for r in rows if r["rrtstar_time"] is not None]),
        ours_time=_median([math.inf if r["ours_time"] is None else r["ours_time"] for r in rows]),
        ours_met=sum(r["ours_time"] is not None for r in rows),
        ratio=_median(ratios),
    )


def cost_after(args: argparse.Namespace, params: dict[str, Any]) -> None:
    """Target 2 (see the module docstring)."""
    for scene in args.scenes:
        for robot in args.robots:
            ratios = []
            for seed in range(1, args.seeds + 1):
                costs = {}
                for name in ("rrtstar", "ours"):
                    ss, _ = _setup(scene, robot, name, params)
                    costs[name] = _solve(ss, args.time, seed)[1]
                ratio = costs["ours"] / costs["rrtstar"] if math.isfinite(costs["rrtstar"]) else None
                emit(measure="cost_after", label=args.label, scene=scene, robot=robot, seed=seed,
                     seconds=args.time, rrtstar_cost=costs["rrtstar"], ours_cost=costs["ours"], ratio=ratio)
                if ratio is not None:
                    ratios.append(ratio)
            emit(measure="cost_after_median", label=args.label, scene=scene, robot=robot, seeds=len(ratios),
                 seconds=args.time, ratio=_median(ratios))


#: The ablation's variants: issue 24's two changes, off, one at a time and both.
VARIANTS: dict[str, dict[str, Any]] = {
    "off": {"informed_fraction": 0.0, "goal_edge_cut": False},
    "cut": {"informed_fraction": 0.0, "goal_edge_cut": True},
    "informed": {"informed_fraction": 0.5, "goal_edge_cut": False},
    "both": {"informed_fraction": 0.5, "goal_edge_cut": True},
}


def ablation(args: argparse.Namespace, params: dict[str, Any]) -> None:
    """Iteration-limited (load-independent): best cost and where the path ends, per variant, robot and seed.

    ``end_distance`` is the reported path's last reference point's distance
    from the goal centre (og.RRTstar's paths end at the goal radius).
    """
    import numpy as np

    for robot in args.robots:
        for name, variant in VARIANTS.items():
            costs, ends = [], []
            for seed in range(1, args.seeds + 1):
                ss, p = _setup("paper", robot, "ours", {**params, **variant, "max_iterations": args.iterations})
                _, cost = _solve(ss, 1e6, seed)
                path = ss.getSolutionPath()
                q = p.robot.state_from_ompl(path.getState(path.getStateCount() - 1))
                ends.append(float(np.linalg.norm(p.robot.position(q[None, :])[0] - np.asarray(p.goal.center))))
                costs.append(cost)
            emit(measure="ablation", variant=name, robot=robot, iterations=args.iterations, costs=costs,
                 end_distance=ends, goal_radius=p.goal.radius, median_cost=_median(costs))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", default="1,2", help="which targets to run (1, 2, ablation; comma-separated)")
    ap.add_argument("--iterations", type=int, default=None, help="the ablation's iterations (default 3000; 1000 with --quick)")
    ap.add_argument("--seeds", type=int, default=None, help="seeds per measurement (default 10; 3 with --quick)")
    ap.add_argument("--time", type=float, default=None, help="target 2's run time [s] (default 10; 2 with --quick)")
    ap.add_argument("--rrt-time", type=float, default=None, help="og.RRTstar's reference run [s] (default 30; 5 with --quick)")
    ap.add_argument("--limit", type=float, default=None, help="target 1's time limit per planner [s] (default 30; 5 with --quick)")
    ap.add_argument("--robot", default="unicycle", help="target 1's robot")
    ap.add_argument("--scenes", default=",".join(SCENES), help="target 2's scenes")
    ap.add_argument("--robots", default=",".join(ROBOTS), help="target 2's robots")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a parameter of our planner")
    ap.add_argument("--label", default="default", help="the variant's name in the output")
    ap.add_argument("--quick", action="store_true", help="short runs (3 seeds, 5 s reference, 2 s runs)")
    args = ap.parse_args(argv)
    quick = args.quick
    args.seeds = args.seeds or (3 if quick else 10)
    args.time = args.time or (2.0 if quick else 10.0)
    args.rrt_time = args.rrt_time or (5.0 if quick else 30.0)
    args.limit = args.limit or (5.0 if quick else 30.0)
    args.iterations = args.iterations or (1000 if quick else 3000)
    args.scenes = [s for s in args.scenes.split(",") if s]
    args.robots = [r for r in args.robots.split(",") if r]
    params = {}
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep:
            print(f"anytime.py: error: --set needs KEY=VALUE, got {item!r}", file=sys.stderr)
            return 2
        params[key] = _value(value)
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_ERROR)
    targets = {t.strip() for t in args.targets.split(",")}
    if "1" in targets:
        time_to_cost(args, params)
    if "2" in targets:
        cost_after(args, params)
    if "ablation" in targets:
        ablation(args, params)
    return 0


if __name__ == "__main__":
    sys.exit(main())
