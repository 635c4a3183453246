"""Path shortcutting in the core (issue 24 item 2): time to og.RRTstar's cost and cost after a run, one JSON line each.

Per seed, in one process: og.RRTstar runs ``--seconds`` on the problem
(polled every 1 ms for the first 0.2 s, then every 10 ms, as
``benchmarks/perf.py`` does); its best cost C and the time it first came
within 10% of C are recorded. Then each of our planners (CBF-RRT\\* and
Adaptive CBF-RRT\\*, the given robot) runs ``--seconds`` on the same problem
with the same OMPL seed, with ``path_shortcut`` off (main's default) and on
(the core's walk, the new default); the time its best cost first got within
10% of C is read from its progress series (improvements are recorded when
they happen). Each line: both times, their ratio, our cost after the run
over C, the iterations it took to get within 10%, the shortcuts applied,
the vertex count and the CPU time the solve got (on a loaded machine far
less than the wall time: the iteration counts are the steadier figure). The
last lines are the medians per planner and setting.

Usage::

    nice -n 10 python benchmarks/shortcut_core.py --seeds 3 --seconds 5
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from typing import Any


def emit(**row: Any) -> None:
    print(json.dumps(row), flush=True)


def rrtstar(scene: Any, robot: Any, seed: int, seconds: float) -> tuple[float, float] | None:
    """(best cost, time to within 10% of it) of og.RRTstar, or None without a solution."""
    from ompl import geometric as og

    import cbf_ompl
    from cbf_ompl.ompl_edge.setups import seed_ompl

    ss = cbf_ompl.make_geometric_setup(scene, robot)
    ss.setPlanner(og.RRTstar(ss.getSpaceInformation()))
    obj = ss.getOptimizationObjective()
    seed_ompl(seed)
    series: list[tuple[float, float]] = []
    t0 = time.perf_counter()
    while (now := time.perf_counter() - t0) < seconds:
        ss.solve(0.001 if now < 0.2 else 0.01)
        if ss.getProblemDefinition().hasExactSolution():
            series.append((time.perf_counter() - t0, ss.getSolutionPath().cost(obj).value()))
    if not series:
        return None
    best = min(c for _, c in series)
    return best, next(t for t, c in series if c <= 1.1 * best)


def ours(scene: Any, robot: Any, seed: int, seconds: float, adaptive: bool, shortcut: bool) -> Any:
    import cbf_ompl
    from cbf_ompl.ompl_edge.setups import seed_ompl

    ss = cbf_ompl.make_geometric_setup(scene, robot)
    planner = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot, adaptive=adaptive, path_shortcut=shortcut)
    ss.setPlanner(planner)
    seed_ompl(seed)
    cpu = time.process_time()
    ss.solve(seconds)
    return planner, time.process_time() - cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="paper")
    ap.add_argument("--robot", default="unicycle")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=5.0)
    args = ap.parse_args()
    import cbf_ompl
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)
    scene, robot = cbf_ompl.load_scene(args.scene), cbf_ompl.make_robot(args.robot)
    table: dict[tuple[str, bool], dict[str, list[float]]] = {}
    for seed in range(1, args.seeds + 1):
        ref = rrtstar(scene, robot, seed, args.seconds)
        if ref is None:
            emit(seed=seed, error="og.RRTstar found no solution")
            continue
        best, t_rrt = ref
        for adaptive in (False, True):
            for shortcut in (False, True):
                p, cpu = ours(scene, robot, seed, args.seconds, adaptive, shortcut)
                hit = next((q for q in p.progress if q["best_cost"] <= 1.1 * best), None)
                t = None if hit is None else hit["time"]
                ratio = math.inf if t is None else t / t_rrt
                row = table.setdefault((p.getName(), shortcut), {"ratio": [], "cost": [], "its": []})
                row["ratio"].append(ratio)
                row["its"].append(math.inf if hit is None else hit["iterations"])
                row["cost"].append(p.best_cost / best)
                emit(
                    scene=args.scene, robot=args.robot, seed=seed, planner=p.getName(), path_shortcut=shortcut,
                    rrtstar_best=round(best, 4), rrtstar_time_to_10pct=round(t_rrt, 4),
                    time_to_10pct=None if t is None else round(t, 4),
                    ratio=None if t is None else round(ratio, 2), cost_over_rrtstar=round(p.best_cost / best, 4),
                    iterations_to_10pct=None if hit is None else int(hit["iterations"]),
                    shortcuts=p.shortcuts, vertices=p.vertices, cpu_s=round(cpu, 2), native_loop=p.native_loop,
                )
    for (name, shortcut), row in table.items():
        med = statistics.median(row["ratio"])
        its = statistics.median(row["its"])
        emit(
            measure="median", planner=name, path_shortcut=shortcut, seeds=len(row["ratio"]),
            time_ratio=None if math.isinf(med) else round(med, 2),
            iterations_to_10pct=None if math.isinf(its) else its,
            cost_over_rrtstar=round(statistics.median(row["cost"]), 4),
        )


if __name__ == "__main__":
    main()
