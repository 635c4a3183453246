"""Target 4 at a fixed iteration count: vertices per CPU second and peak RSS on the 5,000-circle field.

``perf.py --only circles`` runs 10 wall seconds, so on a loaded machine the
tree it measures is as large as the load allows and its peak RSS follows the
tree size. This runs the same scene and planner (``perf.circle_field_scene``,
CBF-RRT*, OMPL seed 1) for a fixed number of iterations instead, so two core
builds grow the same tree and their memory compares directly, and reports the
process's CPU time next to the wall time. Prints one JSON line:

    python -B benchmarks/compact_edges.py [--iterations 130000] [--robot unicycle] [--dense]
        [--set path_shortcut=false] [--set shortcut_share=inf]

``--set key=value`` (repeated) passes a planner parameter (issue 24 target
4's shortcut-walk budget: DEVELOPERS.md, "Shortcut walk budget"); the line
then also carries the core's shortcut counters where the core has them.

``kept_state_rows`` and ``live_pool_rows`` are the tree's kept (not
re-integrated) states and live edge steps (compact edges, issue 24 item 5);
they are absent with a core that predates them.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import perf  # noqa: E402


def _value(text: str) -> object:
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=130_000)
    ap.add_argument("--robot", default="unicycle")
    ap.add_argument("--dense", action="store_true",
                    help="PlannerConfig.compact_edges = False: every edge state kept, none re-integrated")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a planner parameter")
    a = ap.parse_args(argv)
    params = {k: _value(v) for k, v in (item.split("=", 1) for item in a.set)}

    import cbf_ompl
    from cbf_ompl.ompl_edge.setups import seed_ompl
    from cbf_ompl.planning import native_loop

    if a.dense:
        make_config = native_loop._config  # noqa: SLF001

        def dense_config(*args: object) -> object:
            cfg = make_config(*args)
            cfg.compact_edges = False
            return cfg

        native_loop._config = dense_config  # noqa: SLF001

    scene = perf.circle_field_scene()
    robot = cbf_ompl.make_robot(a.robot)
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    planner = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=a.iterations, **params)
    ss.setPlanner(planner)
    seed_ompl(1)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0, c0 = time.perf_counter(), time.process_time()
    ss.solve(1e6)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    tree = planner._tree.native  # noqa: SLF001 - the tree's pool statistics
    out = {
        "robot": a.robot,
        "dense": a.dense,
        "iterations": planner.iterations,
        "vertices": planner.vertices,
        "wall_s": wall,
        "cpu_s": cpu,
        "vertices_per_cpu_s": planner.vertices / cpu,
        "vertices_per_wall_s": planner.vertices / wall,
        "peak_rss_mb_before_solve": rss0,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "live_pool_rows": int(tree.live_pool_rows),
        "pool_rows": int(tree.pool_rows),
        "kept_state_rows": int(getattr(tree, "kept_state_rows", -1)),
        "load_avg_1min": os.getloadavg()[0],
        "params": a.set,
    }
    core = planner._loop._core  # noqa: SLF001 - the core's shortcut counters
    for name in ("shortcuts", "shortcut_attempts", "shortcut_walks", "shortcut_steps", "shortcut_work", "growth_work"):
        if hasattr(core, name):
            out[name] = getattr(core, name)
    best = planner._tree.best_goal()  # noqa: SLF001
    out["best_cost"] = planner._tree.cost(best) if best >= 0 else None  # noqa: SLF001
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
