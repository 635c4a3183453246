"""Soak test: many short planner runs, counting crashes, hangs and unsafe states.

Runs our planners (``cbf-rrt``, ``cbf-rrtstar``, ``adaptive-cbf-rrtstar``,
their ``-shortcut`` variants and ``cbf-rrtstar-control``) on every built-in scene and every robot the scene
accepts, with random seeds and random short time budgets, in one or two
worker processes. Every returned path (exact or approximate) is checked by
the independent verifier :func:`cbf_ompl.app.verify.verify_path`.

Reported (and written as JSON to ``--out``):

* ``runs``: planner runs finished;
* ``crashes``: runs whose status was OMPL's CRASH or that raised out of
  ``plan_once``;
* ``worst_overruns``: the five runs that overran their budget most, with
  their wall and CPU time (a wall time far above the CPU time points at a
  loaded or stalled machine rather than at the planner). ``cpu`` is the
  whole run's (setup, solve, path checks); ``solve_cpu`` is the CPU time of
  the solve alone (``time.thread_time`` around ``setup.solve``: the core runs
  in the calling thread), so ``solve_cpu - time`` is what the planner itself
  worked past its budget;
* ``max_solve_cpu_overrun_s``: the largest ``solve_cpu - time`` over all runs;
* ``hangs``: runs that overran their budget by more than ``--hang-margin``
  seconds of wall *and* CPU time (the planner kept working past its
  termination condition), plus chunks a worker never returned within the
  chunk deadline (a deadlock);
* ``stalls``: runs late by more than the margin on the wall clock only (the
  process was not scheduled: a loaded machine), reported but not failures;
* ``unsafe_states`` and ``unsafe_segments``: totals over all paths (must
  be 0);
* ``exceptions_in_solve``: exceptions that ``CBFRRTstar.solve`` caught and
  logged (``... solve failed``);
* ``rss_mb``: each worker's resident memory (``/proc/self/statm``) at its
  start (after imports), after its first run and at its end; ``growth`` is
  end minus after-first-run (the first run loads the lazily imported
  steering and QP stack).

Usage::

    python benchmarks/soak.py --runs 1000 --jobs 2 --out /tmp/soak_result.json
"""

from __future__ import annotations

import argparse
import json
import logging
import multiprocessing as mp
import os
import random
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

PLANNERS = (
    "cbf-rrt",
    "cbf-rrtstar",
    "adaptive-cbf-rrtstar",
    "cbf-rrtstar-shortcut",
    "adaptive-cbf-rrtstar-shortcut",
    "cbf-rrtstar-control",
)


def rss_mb() -> float:
    """Resident set size of this process [MB], from ``/proc/self/statm``."""
    with open("/proc/self/statm", encoding="ascii") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


class _SolveFailures(logging.Handler):
    """Counts the planner's ``solve failed`` records (exceptions caught inside solve)."""

    def __init__(self) -> None:
        super().__init__(level=logging.ERROR)
        self.count = 0
        self.reasons: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        if "solve failed" in record.getMessage():
            self.count += 1
            if record.exc_info and len(self.reasons) < 20:
                self.reasons.append(repr(record.exc_info[1]))


#: Planners of the moving soak (``--moving``): ours that plan in time, and OMPL's space-time baselines.
MOVING_PLANNERS = (
    "cbf-rrt",
    "cbf-rrtstar",
    "adaptive-cbf-rrtstar",
    "cbf-rrtstar-shortcut",
    "rrt",
    "rrtconnect",
)
#: Added to :data:`MOVING_PLANNERS` by ``--moving --control``: the control setups in space-time
#: (CBF-RRT* and oc.RRT with the CBF propagator; the plain propagator's segments are unchecked by design).
MOVING_CONTROL_PLANNERS = (
    "cbf-rrtstar-control",
    "cbf-control-rrt",
)
#: Random moving scenes of the moving soak, per dimension.
RANDOM_MOVING_SCENES = 12


def random_moving_scene(name: str) -> Any:
    """The random moving scene ``random-moving-<dim>d-<k>``: 4-9 obstacles of mixed shapes, each on a velocity or waypoints.

    Built from its name alone (so workers rebuild it), with a start and a
    goal that no obstacle covers at t = 0.
    """
    from cbf_ompl.exceptions import SceneError
    from cbf_ompl.geometry.scene import Scene

    _, _, d, k = name.split("-")
    dim, rng = int(d[0]), random.Random(f"{name}")
    size = [12.0, 6.0] if dim == 2 else [8.0, 6.0, 4.0]
    start = [0.8] + [s / 2 for s in size[1:]]
    goal = [size[0] - 0.8] + [s / 2 for s in size[1:]]
    while True:
        obstacles = []
        for _ in range(rng.randint(4, 9)):
            c = [rng.uniform(2.0, size[0] - 2.0)] + [rng.uniform(0.5, s - 0.5) for s in size[1:]]
            kind = rng.choice(["circle", "box"] if dim == 2 else ["sphere", "box", "cylinder"])
            r = rng.uniform(0.3, 0.8)
            entry: dict[str, Any] = {"kind": kind}
            if kind in ("circle", "sphere"):
                entry["radius"] = r
            elif kind == "box":
                entry["size"] = [2 * r] * dim
            else:
                entry.update({"radius": r, "length": rng.uniform(0.5, 2.0)})
            speed = rng.uniform(0.1, 0.9)
            if rng.random() < 0.5:
                v = [rng.uniform(-1, 1) for _ in range(dim)]
                n = max(1e-9, sum(x * x for x in v) ** 0.5)
                entry.update({"center": c, "velocity": [speed * x / n for x in v]})
            else:
                pts, t = [c], [0.0]
                for _ in range(rng.randint(1, 4)):
                    q = [rng.uniform(0.5, s - 0.5) for s in size]
                    dist = sum((a - b) ** 2 for a, b in zip(q, pts[-1])) ** 0.5
                    t.append(t[-1] + max(0.1, dist / speed))
                    pts.append(q)
                entry["path"] = [[ti, *p] for ti, p in zip(t, pts)]
            obstacles.append(entry)
        data = {"name": name, "bounds": [[0.0, s] for s in size], "robot_radius": 0.2,
                "start": start, "goal": goal, "goal_radius": 0.4, "obstacles": obstacles}
        scene = Scene.from_dict(data)
        try:
            scene.check_problem(dim)
            return scene
        except SceneError:
            continue  # an obstacle covers the start at t = 0 or the goal: draw again


def soak_scene(name: str) -> Any:
    """A built-in scene or a :func:`random_moving_scene` by name."""
    if name.startswith("random-moving-"):
        return random_moving_scene(name)
    from cbf_ompl.geometry.builtin_scenes import load_scene

    return load_scene(name)


def combos(dims: tuple[int, ...] = (2, 3), moving: bool = False) -> list[tuple[str, str]]:
    """Every (scene, robot) pair of these dimensions and robots that poses a valid problem.

    Static soaks take the static built-in scenes; moving soaks (``moving``)
    the moving built-ins and :data:`RANDOM_MOVING_SCENES` random moving
    scenes per dimension. Each robot is built in its scene's dimension
    (:func:`~cbf_ompl.robots.robot_for_scene`).
    """
    from cbf_ompl.exceptions import SceneError
    from cbf_ompl.robots import robot_for_scene, robot_names
    from cbf_ompl.geometry.builtin_scenes import builtin_scene_names

    names = list(builtin_scene_names())
    if moving:
        names += [f"random-moving-{d}d-{k}" for d in dims for k in range(RANDOM_MOVING_SCENES)]
    out = []
    for s in names:
        scene = soak_scene(s)
        if scene.dim not in dims or scene.is_moving != moving:
            continue
        for r in robot_names():
            try:
                scene.check_problem(robot_for_scene(r, scene).state_dim)
            except SceneError:
                continue
            out.append((s, r))
    return out


def soak_planners(moving: bool = False, control: bool = False) -> tuple[str, ...]:
    """The planners a soak cycles through (``control``: the moving soak's control setups too)."""
    if not moving:
        return PLANNERS
    return MOVING_PLANNERS + (MOVING_CONTROL_PLANNERS if control else ())


def make_tasks(
    n: int, seed: int, t_lo: float, t_hi: float, dims: tuple[int, ...] = (2, 3), moving: bool = False,
    control: bool = False,
) -> list[dict[str, Any]]:
    """``n`` run descriptions cycling through every (scene, robot, planner), random seeds and budgets."""
    rng = random.Random(seed)
    planners = soak_planners(moving, control)
    base = [(s, r, p) for (s, r) in combos(dims, moving) for p in planners]
    tasks = []
    for i in range(n):
        s, r, p = base[i % len(base)]
        tasks.append(
            {
                "scene": s,
                "robot": r,
                "planner": p,
                "seed": rng.randint(1, 2**31 - 1),
                "time": round(rng.uniform(t_lo, t_hi), 3),
            }
        )
    return tasks


def run_chunk(tasks: list[dict[str, Any]], hang_margin: float) -> dict[str, Any]:
    """Worker: run ``tasks`` in this process and return the tallies."""
    from cbf_ompl._logging import configure_logging

    configure_logging(-1)
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    from cbf_ompl.app.plan import plan_once
    from cbf_ompl.robots import robot_for_scene

    handler = _SolveFailures()
    logging.getLogger("cbf_ompl").addHandler(handler)
    import cbf_ompl.app.plan as plan_module

    solve_cpu = [0.0]
    solve_ours = plan_module._solve_ours  # noqa: SLF001 - the soak times the solve alone

    def timed_solve(*args: Any) -> Any:
        c0 = time.thread_time()
        try:
            return solve_ours(*args)
        finally:
            solve_cpu[0] = time.thread_time() - c0

    plan_module._solve_ours = timed_solve  # noqa: SLF001
    scenes = {}
    out: dict[str, Any] = {
        "runs": 0,
        "crashes": 0,
        "hangs": 0,
        "unsafe_states": 0,
        "unsafe_segments": 0,
        "solved": 0,
        "with_path": 0,
        "statuses": {},
        "errors": [],
        "overruns": [],
        "max_overrun": 0.0,
        "max_cpu_overrun": 0.0,
        "max_solve_cpu_overrun": 0.0,
        "stalls": 0,
        "worst_overruns": [],
        "rss_start_mb": rss_mb(),
        "rss_first_mb": None,
        "rss_end_mb": None,
    }
    for task in tasks:
        scene = scenes.get(task["scene"]) or scenes.setdefault(task["scene"], soak_scene(task["scene"]))
        robot = robot_for_scene(task["robot"], scene)
        t0 = time.perf_counter()
        c0 = time.process_time()
        solve_cpu[0] = 0.0
        try:
            rec = plan_once(scene, robot, task["planner"], task["time"], task["seed"], with_tree=False).record
        except Exception as e:  # noqa: BLE001 - a soak counts every failure
            out["crashes"] += 1
            out["errors"].append({**task, "error": repr(e)})
            rec = None
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
        out["runs"] += 1
        if out["rss_first_mb"] is None:
            out["rss_first_mb"] = rss_mb()
        # plan_once's own time includes setup; the planner's overrun is what counts.
        overrun = (rec["time"] if rec else wall) - task["time"]
        out["max_overrun"] = max(out["max_overrun"], overrun)
        out["max_solve_cpu_overrun"] = max(out["max_solve_cpu_overrun"], solve_cpu[0] - task["time"])
        entry = {**task, "overrun": overrun, "wall": wall, "cpu": cpu, "solve_cpu": solve_cpu[0]}
        out["worst_overruns"] = sorted([*out["worst_overruns"], entry],
                                       key=lambda e: -e["overrun"])[:5]
        cpu_overrun = cpu - task["time"]
        out["max_cpu_overrun"] = max(out["max_cpu_overrun"], cpu_overrun)
        if overrun > hang_margin:
            if cpu_overrun > hang_margin:
                # Busy past its budget: the planner ignored its termination condition.
                out["hangs"] += 1
            else:
                # Late on the wall clock without using the CPU: the process was
                # not scheduled (a loaded or stalled machine), not a planner hang.
                out["stalls"] += 1
            out["overruns"].append(entry)
        if rec is None:
            continue
        status = str(rec["status"])
        out["statuses"][status] = out["statuses"].get(status, 0) + 1
        if "crash" in status.lower():
            out["crashes"] += 1
            out["errors"].append({**task, "error": status})
        out["solved"] += int(bool(rec["solved"]))
        if rec["unsafe_states"] is not None:
            out["with_path"] += 1
            out["unsafe_states"] += int(rec["unsafe_states"])
            out["unsafe_segments"] += int(rec["unsafe_segments"])
            if rec["unsafe_states"] or rec["unsafe_segments"]:
                out["errors"].append({**task, "error": "unsafe path"})
    out["rss_end_mb"] = rss_mb()
    out["exceptions_in_solve"] = handler.count
    out["exception_reasons"] = handler.reasons
    logging.getLogger("cbf_ompl").removeHandler(handler)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (1 or 2 recommended)")
    parser.add_argument("--seed", type=int, default=12345, help="seed of the task generator")
    parser.add_argument("--min-time", type=float, default=0.05)
    parser.add_argument("--max-time", type=float, default=0.3)
    parser.add_argument("--hang-margin", type=float, default=5.0, help="overrun [s] counted as a hang")
    parser.add_argument("--out", default="/tmp/soak_result.json")
    parser.add_argument("--dims", default="2,3", help="workspace dimensions of the built-in scenes to soak, e.g. 3")
    parser.add_argument("--moving", action="store_true", help="soak moving scenes (built-in and random) with MOVING_PLANNERS")
    parser.add_argument(
        "--control", action="store_true", help="with --moving: the control setups too (MOVING_CONTROL_PLANNERS)"
    )
    args = parser.parse_args(argv)
    if args.control and not args.moving:
        parser.error("--control applies to the moving soak (--moving) only")

    dims = tuple(int(d) for d in args.dims.split(","))
    tasks = make_tasks(args.runs, args.seed, args.min_time, args.max_time, dims, args.moving, args.control)
    jobs = max(1, args.jobs)
    chunks = [tasks[k::jobs] for k in range(jobs)]
    t0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    lost_chunks = 0
    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futures = [pool.submit(run_chunk, c, args.hang_margin) for c in chunks]
        for c, fut in zip(chunks, futures):
            # A chunk may take its budgets plus generous per-run overhead.
            deadline = sum(t["time"] for t in c) + 3.0 * len(c) + 120.0
            try:
                results.append(fut.result(timeout=deadline))
            except FutureTimeout:
                lost_chunks += 1
            except Exception as e:  # noqa: BLE001 - a dead worker is a crash of its chunk
                results.append({"runs": 0, "crashes": len(c), "hangs": 0, "errors": [repr(e)]})
    wall = time.perf_counter() - t0

    def total(key: str) -> int:
        return int(sum(r.get(key, 0) for r in results))

    statuses: dict[str, int] = {}
    for r in results:
        for k, v in r.get("statuses", {}).items():
            statuses[k] = statuses.get(k, 0) + v
    import cbf_ompl

    summary = {
        "command": " ".join([os.path.basename(sys.executable), *sys.argv]),
        "cbf_ompl_version": cbf_ompl.__version__,
        "requested_runs": args.runs,
        "jobs": jobs,
        "budget_s": [args.min_time, args.max_time],
        "planners": list(soak_planners(args.moving, args.control)),
        "combos": [list(c) for c in combos(dims, args.moving)],
        "runs": total("runs"),
        "crashes": total("crashes"),
        "hangs": total("hangs") + lost_chunks,
        "lost_chunks": lost_chunks,
        "unsafe_states": total("unsafe_states"),
        "unsafe_segments": total("unsafe_segments"),
        "exceptions_in_solve": total("exceptions_in_solve"),
        "solved": total("solved"),
        "with_path": total("with_path"),
        "statuses": statuses,
        "stalls": total("stalls"),
        "max_overrun_s": max((r.get("max_overrun", 0.0) for r in results), default=0.0),
        "max_cpu_overrun_s": max((r.get("max_cpu_overrun", 0.0) for r in results), default=0.0),
        "max_solve_cpu_overrun_s": max((r.get("max_solve_cpu_overrun", 0.0) for r in results), default=0.0),
        "rss_mb": [
            {
                "start": r.get("rss_start_mb"),
                "first": r.get("rss_first_mb"),
                "end": r.get("rss_end_mb"),
                "growth": (r["rss_end_mb"] - r["rss_first_mb"]) if r.get("rss_first_mb") else None,
            }
            for r in results
        ],
        "errors": [e for r in results for e in r.get("errors", [])][:50],
        "exception_reasons": [e for r in results for e in r.get("exception_reasons", [])][:20],
        "overruns": [e for r in results for e in r.get("overruns", [])][:50],
        "worst_overruns": sorted(
            (e for r in results for e in r.get("worst_overruns", [])), key=lambda e: -e["overrun"]
        )[:5],
        "wall_time_s": wall,
    }
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(summary, f, indent=2)
    growth = [m["growth"] for m in summary["rss_mb"] if m["growth"] is not None]
    rss = [tuple(round(m[k] or 0.0, 1) for k in ("start", "first", "end")) for m in summary["rss_mb"]]
    print(
        f"soak: runs={summary['runs']} crashes={summary['crashes']} hangs={summary['hangs']} "
        f"unsafe_states={summary['unsafe_states']} unsafe_segments={summary['unsafe_segments']} "
        f"exceptions_in_solve={summary['exceptions_in_solve']} solved={summary['solved']} "
        f"max_overrun={summary['max_overrun_s']:.3f}s (cpu {summary['max_cpu_overrun_s']:.3f}s, "
        f"solve cpu {summary['max_solve_cpu_overrun_s']:.3f}s) "
        f"stalls={summary['stalls']} "
        f"rss_mb(start,first,end)={rss} "
        f"max_growth={max(growth, default=0.0):.1f}MB wall={wall:.0f}s -> {args.out}"
    )
    ok = (
        summary["crashes"] == 0
        and summary["hangs"] == 0
        and summary["unsafe_states"] == 0
        and summary["runs"] == args.runs
        and max(growth, default=0.0) < 50.0
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
