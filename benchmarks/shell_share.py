"""Where a CBF-RRT* run's wall time goes: inside the core's ``Planner::run`` or in the Python shell around it.

One JSON line per run: wall time of ``ss.solve(T)``, the time spent inside
the core's ``run`` calls (summed around each call), their number (slices),
vertices per second; with ``--rrt``, og.RRTstar on the same problem and seed
after it, in the same process (its vertices per second and cost).

``AB_ROOT=/path/to/a/copy`` runs the ``cbf_ompl`` package found there instead
of the installed one (the editable install's import hook is removed first:
it takes precedence over ``PYTHONPATH``). With a copy of another commit's
Python files and this build's ``_core`` module, two shells run on the same
core, interleaved (DEVELOPERS.md, the ``rate`` section)::

    git archive 0af851f cbf_ompl | tar -x -C /tmp/main_pkg
    cp .venv/lib/python3.11/site-packages/cbf_ompl/native/_core*.so /tmp/main_pkg/cbf_ompl/native/
    AB_ROOT=/tmp/main_pkg python benchmarks/shell_share.py 10 1 --rrt
    python benchmarks/shell_share.py 10 1 --rrt

Usage::

    python benchmarks/shell_share.py SECONDS [SEED] [--rrt] [--profile] [--scene paper] [--robot unicycle]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import sys
import time
from typing import Any

_ROOT = os.environ.get("AB_ROOT")
if _ROOT:
    sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f).lower() and "skbc" not in repr(f).lower()]
    sys.path.insert(0, _ROOT)

import cbf_ompl  # noqa: E402
from ompl import base as ob  # noqa: E402
from ompl import geometric as og  # noqa: E402
from ompl import util as ou  # noqa: E402

from cbf_ompl.ompl_edge.setups import seed_ompl  # noqa: E402

try:
    from cbf_ompl.planning import native_loop as _loop_module
except ImportError:  # builds before the loop moved (issue 23)
    from cbf_ompl.native import planner_loop as _loop_module  # type: ignore[no-redef]

_CORE = {"seconds": 0.0, "calls": 0}


class _TimedCore:
    """The core planner with its ``run`` timed; every other attribute passed through."""

    def __init__(self, core: Any) -> None:
        self._core = core

    def run(self, *args: Any) -> Any:
        t = time.perf_counter()
        try:
            return self._core.run(*args)
        finally:
            _CORE["seconds"] += time.perf_counter() - t
            _CORE["calls"] += 1

    def __getattr__(self, name: str) -> Any:
        return getattr(self._core, name)


def _time_the_core() -> None:
    init = _loop_module.NativeLoop.__init__

    def patched(self: Any, *args: Any, **kwargs: Any) -> None:
        init(self, *args, **kwargs)
        self._core = _TimedCore(self._core)

    _loop_module.NativeLoop.__init__ = patched


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("seconds", type=float)
    ap.add_argument("seed", type=int, nargs="?", default=1)
    ap.add_argument("--rrt", action="store_true", help="og.RRTstar after it, same problem and seed")
    ap.add_argument("--profile", action="store_true", help="cProfile the solve; the top 20 by own time to stderr")
    ap.add_argument("--scene", default="paper")
    ap.add_argument("--robot", default="unicycle")
    args = ap.parse_args()
    ou.setLogLevel(ou.LOG_NONE)
    _time_the_core()
    scene, robot = cbf_ompl.load_scene(args.scene), cbf_ompl.make_robot(args.robot)
    build = _ROOT or sys.prefix
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    planner = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot)
    ss.setPlanner(planner)
    seed_ompl(args.seed)
    profiler = cProfile.Profile() if args.profile else None
    t0 = time.perf_counter()
    if profiler is not None:
        profiler.enable()
    ss.solve(args.seconds)
    if profiler is not None:
        profiler.disable()
    wall = time.perf_counter() - t0
    if profiler is not None:
        pstats.Stats(profiler, stream=sys.stderr).sort_stats("tottime").print_stats(20)
    print(json.dumps({
        "build": build, "planner": planner.getName(), "seed": args.seed, "wall": round(wall, 3),
        "vertices": planner.vertices, "v_per_s": round(planner.vertices / wall), "core_s": round(_CORE["seconds"], 3),
        "core_share": round(_CORE["seconds"] / wall, 4), "slices": _CORE["calls"], "iterations": planner.iterations,
        "goal_trajectories": len(planner.goal_trajectories), "tree_cost": planner.best_cost,
    }), flush=True)
    if args.rrt:
        ss2 = cbf_ompl.make_geometric_setup(scene, robot)
        rrt = og.RRTstar(ss2.getSpaceInformation())
        ss2.setPlanner(rrt)
        seed_ompl(args.seed)
        t0 = time.perf_counter()
        ss2.solve(args.seconds)
        wall2 = time.perf_counter() - t0
        pd = ob.PlannerData(ss2.getSpaceInformation())
        rrt.getPlannerData(pd)
        solved = ss2.getProblemDefinition().hasExactSolution()
        cost = ss2.getSolutionPath().cost(ss2.getOptimizationObjective()).value() if solved else None
        print(json.dumps({"build": build, "planner": "og.RRTstar", "seed": args.seed, "wall": round(wall2, 3),
                          "vertices": pd.numVertices(), "v_per_s": round(pd.numVertices() / wall2), "cost": cost}),
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
