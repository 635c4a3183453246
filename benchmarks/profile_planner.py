"""Where a planner's time goes: a fixed number of iterations under cProfile.

Runs CBF-RRT* or Adaptive CBF-RRT* (rewiring and extToGoal on) for
``--iterations`` iterations on a built-in scene, profiled with cProfile, and
prints JSON lines:

* one ``profile_total`` line: iterations, vertices, CPU seconds under the
  profiler and the same per iteration;
* one ``profile_module`` line per project module (and one each for numpy's
  Python code, builtins, OMPL and "other"): the own time (cProfile's
  ``tottime``) spent in its functions, in seconds and as a share of the
  total;
* one ``profile_function`` line for each of the ``--top`` functions with the
  most own time.

``--no-profile`` runs the same iterations without the profiler and prints
one ``cpu_total`` line (CPU seconds, vertices per CPU second) instead.

A fixed iteration count, not a time budget, makes two runs comparable: with
the same seed the planner grows the same tree. The native core's time is
counted as the own time of the steering methods that call it
(``cbf_ompl.steering``): cProfile sees no C++ frames. Profiling slows
Python code far more than C++ code, so shares are a guide to
where the time goes, not a speed measurement; ``benchmarks/perf.py`` measures
speed.

Usage::

    python benchmarks/profile_planner.py --iterations 1500
    python benchmarks/profile_planner.py --iterations 1500 --no-profile
    python benchmarks/profile_planner.py --scene circle-field --iterations 3000
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import sys
import time
from collections import defaultdict
from typing import Any


#: --scene value for benchmarks/perf.py's generated 5,000-circle, 100 m x 100 m field (issue 13, target 4).
CIRCLE_FIELD = "circle-field"


def emit(**rec: Any) -> None:
    print(json.dumps(rec), flush=True)


def _module_of(filename: str) -> str:
    """The project module a profiled function belongs to, or builtins / numpy / ompl / other."""
    if filename == "~":
        return "builtins"  # C functions called from Python: numpy methods, math, list operations
    norm = filename.replace(os.sep, "/")
    if "/cbf_ompl/" in norm:
        return "cbf_ompl." + norm.rsplit("/cbf_ompl/", 1)[1].removesuffix(".py").replace("/", ".")
    if "/numpy/" in norm:
        return "numpy"
    if "/ompl/" in norm:
        return "ompl"
    return "other"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="paper", help=f"a built-in scene, or {CIRCLE_FIELD} (perf.py's 5,000 circles)")
    ap.add_argument("--robot", default="unicycle")
    ap.add_argument("--planner", choices=("cbf-rrtstar", "adaptive-cbf-rrtstar"), default="cbf-rrtstar")
    ap.add_argument("--iterations", type=int, default=1500)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--top", type=int, default=15, help="functions to list by own time")
    ap.add_argument(
        "--no-profile",
        action="store_true",
        help="run without the profiler and report only CPU seconds",
    )
    args = ap.parse_args(argv)
    if args.iterations < 1:
        ap.error(f"--iterations must be at least 1, got {args.iterations}")

    import cbf_ompl
    from cbf_ompl.ompl_edge.setups import seed_ompl

    seed_ompl(args.seed)
    if args.scene == CIRCLE_FIELD:
        from perf import circle_field_scene  # benchmarks/ is the script's directory, first on sys.path

        scene = circle_field_scene()
    else:
        scene = cbf_ompl.load_scene(args.scene)
    robot = cbf_ompl.make_robot(args.robot)
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    planner = cbf_ompl.CBFRRTstar(
        ss.getSpaceInformation(),
        scene,
        robot,
        adaptive=args.planner == "adaptive-cbf-rrtstar",
        max_iterations=args.iterations,
    )
    ss.setPlanner(planner)

    def run_summary(cpu: float) -> dict[str, Any]:
        return dict(
            planner=planner.getName(),
            scene=args.scene,
            robot=args.robot,
            seed=args.seed,
            iterations=planner.iterations,
            vertices=planner.vertices,
            best_cost=planner.best_cost,
            cpu_s=round(cpu, 3),
            cpu_ms_per_iteration=round(1e3 * cpu / max(planner.iterations, 1), 3),
        )

    if args.no_profile:
        t0 = time.process_time()
        ss.solve(3600.0)
        cpu = time.process_time() - t0
        emit(measure="cpu_total", **run_summary(cpu), vertices_per_cpu_s=round(planner.vertices / cpu, 1))
        return 0
    profiler = cProfile.Profile(time.process_time)
    profiler.enable()
    ss.solve(3600.0)
    profiler.disable()

    stats = pstats.Stats(profiler)
    rows = stats.stats  # type: ignore[attr-defined]
    total = sum(tt for (_, _, tt, _, _) in rows.values())
    by_module: dict[str, float] = defaultdict(float)
    for (filename, _, _), (_, _, tt, _, _) in rows.items():
        by_module[_module_of(filename)] += tt
    emit(measure="profile_total", **run_summary(total))
    for module, tt in sorted(by_module.items(), key=lambda kv: -kv[1]):
        emit(measure="profile_module", module=module, own_s=round(tt, 3), share=round(tt / total, 4))
    top = sorted(rows.items(), key=lambda kv: -kv[1][2])[: args.top]
    for (filename, line, name), (_, calls, tt, ct, _) in top:
        emit(
            measure="profile_function",
            function=f"{_module_of(filename)}:{name}:{line}",
            calls=calls,
            own_s=round(tt, 3),
            cumulative_s=round(ct, 3),
            share=round(tt / total, 4),
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
