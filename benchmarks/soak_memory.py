"""Where a soak worker's memory goes: RSS, Python allocations and live objects over many runs (issue 22).

Runs the soak's tasks (:func:`benchmarks.soak.make_tasks`: the same scenes,
robots, planners, seeds and budgets) one after another in this process, the
way one soak worker does, and prints

* the resident set size (``psutil``) every ``--every`` runs, and the growth
  per 1,000 runs fitted after the warm-up (the first ``--warmup`` runs load
  the lazily imported modules and fill the per-scene caches);
* with ``--tracemalloc``: the Python allocations that grew most between the
  end of the warm-up and the end (tracemalloc, 25 frames), by traceback;
* the live object counts by type that grew most over the same span
  (``gc.get_objects``).

Usage::

    python benchmarks/soak_memory.py --runs 400 --every 50 [--tracemalloc] [--only-scene office]
"""

from __future__ import annotations

import argparse
import collections
import gc
import os
import sys
import time
import tracemalloc

import psutil

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import soak  # noqa: E402


def type_counts() -> collections.Counter[str]:
    return collections.Counter(type(o).__qualname__ for o in gc.get_objects())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=400)
    parser.add_argument("--every", type=int, default=50)
    parser.add_argument("--warmup", type=int, default=100)
    parser.add_argument("--seed", type=int, default=20261223)
    parser.add_argument("--tracemalloc", action="store_true")
    parser.add_argument("--only-scene", help="keep only this scene's tasks")
    parser.add_argument("--only-planner", help="keep only this planner's tasks")
    parser.add_argument("--max-time", type=float, default=0.3)
    args = parser.parse_args(argv)

    from cbf_ompl._logging import configure_logging

    configure_logging(-1)
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    from cbf_ompl.app.plan import plan_once
    from cbf_ompl.geometry.builtin_scenes import load_scene
    from cbf_ompl.robots import make_robot

    tasks = soak.make_tasks(args.runs * 20, args.seed, 0.05, args.max_time)
    if args.only_scene:
        tasks = [t for t in tasks if t["scene"] == args.only_scene]
    if args.only_planner:
        tasks = [t for t in tasks if t["planner"] == args.only_planner]
    tasks = tasks[: args.runs]
    proc = psutil.Process()
    scenes: dict[str, object] = {}
    if args.tracemalloc:
        tracemalloc.start(25)
    samples: list[tuple[int, float]] = []
    base_snapshot = base_types = None
    t0 = time.perf_counter()
    for k, task in enumerate(tasks, start=1):
        scene = scenes.get(task["scene"]) or scenes.setdefault(task["scene"], load_scene(task["scene"]))
        plan_once(scene, make_robot(task["robot"]), task["planner"], task["time"], task["seed"], with_tree=False)
        if k % args.every == 0 or k == len(tasks):
            rss = proc.memory_info().rss / 2**20
            samples.append((k, rss))
            traced = tracemalloc.get_traced_memory()[0] / 2**20 if args.tracemalloc else float("nan")
            print(f"run {k:5d}  rss {rss:7.1f} MB  traced {traced:7.1f} MB  {time.perf_counter() - t0:6.0f} s", flush=True)
        if k == args.warmup:
            gc.collect()
            base_types = type_counts()
            if args.tracemalloc:
                base_snapshot = tracemalloc.take_snapshot()
    after = [(k, r) for k, r in samples if k >= args.warmup]
    if len(after) >= 2:
        (k0, r0), (k1, r1) = after[0], after[-1]
        print(f"growth after warm-up: {r1 - r0:.1f} MB over {k1 - k0} runs = {(r1 - r0) / (k1 - k0) * 1000:.1f} MB per 1,000 runs")
    if base_types is not None:
        gc.collect()
        diff = type_counts()
        diff.subtract(base_types)
        print("live objects that grew most:", [(n, c) for n, c in diff.most_common(15) if c > 0])
    if base_snapshot is not None:
        top = tracemalloc.take_snapshot().compare_to(base_snapshot, "traceback")
        for stat in top[:8]:
            print(f"\n+{stat.size_diff / 2**10:.0f} KiB in {stat.count_diff:+d} blocks")
            for line in stat.traceback.format()[-12:]:
                print("   ", line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
