"""Issue 24 target 4's shortcut-walk budget: the core's walk counters along a run, one JSON line per chunk.

``--mode counters`` (default): the 5,000-circle field (``perf.circle_field_scene``,
CBF-RRT*, OMPL seed 1), grown ``--chunk`` iterations at a time up to
``--iterations``; each line has the iterations, vertices, process CPU time,
the core's ``shortcut_attempts`` / ``shortcut_walks`` / ``shortcut_steps`` /
``shortcut_work`` / ``growth_work`` (where the core has them), the shortcuts
and the best path's vertices and cost. ``--mode early``: Adaptive CBF-RRT*
(defaults) on ``paper``, the best cost after 250, 500, 1,000 and 2,000
iterations per seed (iteration counts, so the machine's load does not
matter; compare two builds with DEVELOPERS.md's A/B recipe).

Usage::

    nice -n 10 python -B benchmarks/shortcut_budget.py --iterations 130000 --chunk 10000 [--set shortcut_share=inf]
    nice -n 10 python -B benchmarks/shortcut_budget.py --mode early --seeds 3
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from typing import Any

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import perf  # noqa: E402
from compact_edges import _value  # noqa: E402

COUNTERS = ("shortcut_attempts", "shortcut_walks", "shortcut_steps", "shortcut_work", "growth_work")


def emit(**row: Any) -> None:
    print(json.dumps(row), flush=True)


def counters(iterations: int, chunk: int, params: dict[str, Any]) -> None:
    import cbf_ompl
    from cbf_ompl.ompl_edge.setups import seed_ompl

    scene = perf.circle_field_scene()
    robot = cbf_ompl.make_robot("unicycle")
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    planner = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=chunk, **params)
    ss.setPlanner(planner)
    seed_ompl(1)
    c0 = time.process_time()
    while planner.iterations < iterations:
        planner.set_param("max_iterations", min(iterations, planner.iterations + chunk))
        ss.solve(1e6)
        core, tree = planner._loop._core, planner._tree  # noqa: SLF001 - the core's counters
        best = tree.best_goal()
        row = {"iterations": planner.iterations, "vertices": planner.vertices, "cpu_s": time.process_time() - c0,
               "shortcuts": planner.shortcuts, "path_vertices": len(tree.chain(best)) if best >= 0 else 0,
               "best_cost": tree.cost(best) if best >= 0 else None}
        row.update({k: getattr(core, k) for k in COUNTERS if hasattr(core, k)})
        emit(**row)
    emit(peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, params=params)


def early(seeds: int, params: dict[str, Any]) -> None:
    import cbf_ompl
    from cbf_ompl.ompl_edge.setups import seed_ompl

    for seed in range(1, seeds + 1):
        scene, robot = cbf_ompl.load_scene("paper"), cbf_ompl.make_robot("unicycle")
        ss = cbf_ompl.make_geometric_setup(scene, robot)
        planner = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot, adaptive=True, max_iterations=250,
                                      **params)
        ss.setPlanner(planner)
        seed_ompl(seed)
        row: dict[str, Any] = {"seed": seed}
        for n in (250, 500, 1000, 2000):
            planner.set_param("max_iterations", n)
            ss.solve(600.0)
            best = planner._tree.best_goal()  # noqa: SLF001
            row[f"cost_{n}"] = planner._tree.cost(best) if best >= 0 else None  # noqa: SLF001
        emit(**row, shortcuts=planner.shortcuts, params=params)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=("counters", "early"), default="counters")
    ap.add_argument("--iterations", type=int, default=130_000)
    ap.add_argument("--chunk", type=int, default=10_000)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a planner parameter")
    a = ap.parse_args(argv)
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)
    params = {k: _value(v) for k, v in (item.split("=", 1) for item in a.set)}
    if a.mode == "early":
        early(a.seeds, params)
    else:
        counters(a.iterations, a.chunk, params)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
