"""Speed measurements for the targets of the speed issue, one JSON line each.

1. ``vertices_per_s``: CBF-RRT* and Adaptive CBF-RRT* vertices per second
   over a ``--run`` second run (rewiring and extToGoal on).
2. ``first_solution``: Adaptive CBF-RRT*'s time to its first exact solution,
   median over ``--seeds`` seeds.
3. ``time_to_cost``: og.RRTstar runs ``--rrt`` seconds; its best cost C and the
   time it first came within 10% of C are recorded (RRT* polled every 1 ms
   for the first 0.2 s, then every 10 ms);
   Adaptive CBF-RRT* then runs on the same problem with the same seed, once
   as the paper has it and once with path shortcutting (``path_shortcut``),
   and the time it first gets within 10% of C is taken from its progress
   series (every improvement is recorded when it happens). Reported per seed
   and variant: both times and their ratio; then the median ratio over the
   seeds, per variant, with the iterations it took. (The split into
   steering and the rest of the old Python loop is gone: the iteration runs
   in the core, ``native_loop`` on each line says so.)
4. ``steps_per_s``: safe integration steps per second of exploratory steering,
   one trajectory at a time and in lockstep batches of 64.
5. ``peak_rss_mb``: peak resident memory after a ``--long`` second run.
6. ``core_steps_per_s`` (issue 13, target 5): single-trajectory exploratory
   steering inside the native core, no Python per call (the core's
   ``_testing.time_explore``), one trajectory after another.
7. ``side_by_side`` (targets 1 and 2): vertices per second of CBF-RRT*,
   Adaptive CBF-RRT* and og.RRTstar on the same problem in one run, and each
   one's best cost at the end (``--robot double-integrator``: target 2).
8. ``circle_field`` (target 4): a generated 100 m x 100 m scene with 5,000
   circles; CBF-RRT* vertices per second and the process's peak resident
   memory after the run (run it alone, ``--only circles``, for the RSS);
   then ``circle_field_core_steps_per_s``, the core's exploratory steering
   speed on that field as in 6 (what the obstacle culling costs per step),
   and ``circle_field_cull_cpu_us``: CPU microseconds per culling call
   through the shape grid and by the linear scan, same process, interleaved.

All on the built-in ``paper`` scene with the unicycle unless told otherwise.

Usage::

    python benchmarks/perf.py            # the full set (a few minutes)
    python benchmarks/perf.py --quick    # shorter runs, same measurements
    python benchmarks/perf.py --only cost,first
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np


#: Measurement names for ``--only``, in the order they run.
MEASURES = ("steps", "vertices", "first", "cost", "rss", "core", "side", "circles")


def emit(**rec: Any) -> None:
    print(json.dumps(rec), flush=True)


def _setup(scene_name: str, robot_name: str, adaptive: bool, rewire: bool = True, **params: Any) -> tuple[Any, Any]:
    import cbf_ompl

    scene = cbf_ompl.load_scene(scene_name)
    robot = cbf_ompl.make_robot(robot_name)
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    planner = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot, adaptive=adaptive, rewire=rewire, **params)
    ss.setPlanner(planner)
    return ss, planner


def vertices_per_second(scene: str, robot: str, seconds: float) -> None:
    from cbf_ompl.ompl_edge.setups import seed_ompl

    for adaptive in (False, True):
        ss, planner = _setup(scene, robot, adaptive)
        seed_ompl(1)
        t0 = time.perf_counter()
        ss.solve(seconds)
        wall = time.perf_counter() - t0
        emit(
            measure="vertices_per_s",
            planner=planner.getName(),
            scene=scene,
            robot=robot,
            seconds=wall,
            vertices=planner.vertices,
            value=planner.vertices / wall,
        )


def first_solution(scene: str, robot: str, seeds: int, budget: float) -> None:
    from ompl import base as ob
    from cbf_ompl.ompl_edge.setups import seed_ompl

    times = []
    for seed in range(1, seeds + 1):
        ss, planner = _setup(scene, robot, True)
        seed_ompl(seed)
        # Stop at the first exact solution (the planner reports it at once).
        ss.solve(ob.plannerOrTerminationCondition(
            ob.timedPlannerTerminationCondition(budget),
            ob.exactSolnPlannerTerminationCondition(ss.getProblemDefinition()),
        ))
        t = planner.first_solution_time
        times.append(math.inf if t is None else t)
    emit(
        measure="first_solution",
        planner="AdaptiveCBFRRTstar",
        scene=scene,
        robot=robot,
        seeds=seeds,
        times=[None if math.isinf(t) else round(t, 4) for t in times],
        value=statistics.median(times),
    )


#: The variants of target 3: the paper's Adaptive CBF-RRT*, and the same with path shortcutting.
TIME_TO_COST_VARIANTS: dict[str, dict[str, Any]] = {
    "AdaptiveCBFRRTstar": {},
    "AdaptiveCBFRRTstarShortcut": {"path_shortcut": True},
}


def time_to_cost(scene_name: str, robot_name: str, rrt_seconds: float, ours_seconds: float, seeds: int) -> None:
    """One JSON line per seed and variant plus the median ratios (og.RRTstar polled every 1-10 ms)."""
    from ompl import geometric as og
    from cbf_ompl.ompl_edge.setups import seed_ompl

    import cbf_ompl

    scene = cbf_ompl.load_scene(scene_name)
    robot = cbf_ompl.make_robot(robot_name)
    ratios: dict[str, list[float]] = {name: [] for name in TIME_TO_COST_VARIANTS}
    for seed in range(1, seeds + 1):
        ss = cbf_ompl.make_geometric_setup(scene, robot)
        rrt = og.RRTstar(ss.getSpaceInformation())
        ss.setPlanner(rrt)
        obj = ss.getOptimizationObjective()
        seed_ompl(seed)
        # Repeated solve calls continue the search (GUIDE §1.2). RRT* gets
        # close to its best within tens of milliseconds, so it is polled every
        # 1 ms for the first 0.2 s and every 10 ms after that.
        series: list[tuple[float, float]] = []
        t0 = time.perf_counter()
        while (now := time.perf_counter() - t0) < rrt_seconds:
            ss.solve(0.001 if now < 0.2 else 0.01)
            if ss.getProblemDefinition().hasExactSolution():
                series.append((time.perf_counter() - t0, ss.getSolutionPath().cost(obj).value()))
        if not series:
            emit(measure="time_to_cost", seed=seed, error="og.RRTstar found no solution", value=None)
            continue
        best = min(c for _, c in series)
        target = 1.1 * best
        t_rrt = next(t for t, c in series if c <= target)
        for name, params in TIME_TO_COST_VARIANTS.items():
            ss2, planner = _setup(scene_name, robot_name, True, **params)
            seed_ompl(seed)
            ss2.solve(ours_seconds)
            hit = next((p for p in planner.progress if p["best_cost"] <= target), None)
            t_ours = None if hit is None else hit["time"]
            ratio = math.inf if t_ours is None else t_ours / t_rrt
            ratios[name].append(ratio)
            emit(
                measure="time_to_cost",
                planner=name,
                scene=scene_name,
                robot=robot_name,
                seed=seed,
                rrtstar_best_cost=best,
                target_cost=target,
                rrtstar_time=t_rrt,
                adaptive_time=t_ours,
                adaptive_first_solution=planner.first_solution_time,
                adaptive_best_cost=planner.best_cost,
                iterations_to_target=None if hit is None else int(hit["iterations"]),
                native_loop=planner.native_loop,
                value=None if t_ours is None else ratio,
            )
    for name, rs in ratios.items():
        if rs:
            med = statistics.median(rs)
            emit(measure="time_to_cost_median", planner=name, seeds=len(rs), value=None if math.isinf(med) else med)


def steps_per_second(scene_name: str, robot_name: str, seconds: float) -> None:
    import cbf_ompl

    scene = cbf_ompl.load_scene(scene_name)
    robot = cbf_ompl.make_robot(robot_name)
    rng = np.random.default_rng(0)
    (x0, x1), (y0, y1) = scene.bounds
    steer = cbf_ompl.ExploratorySteering(robot, scene.barriers())
    for batch in (1, 64):
        starts = np.zeros((0, robot.state_dim))
        while len(starts) < batch:
            c = np.zeros((batch, robot.state_dim))
            c[:, 0] = rng.uniform(x0, x1, batch)
            c[:, 1] = rng.uniform(y0, y1, batch)
            starts = np.vstack([starts, c[scene.is_free(c[:, :2])]])
        starts = starts[:batch]
        targets = starts.copy()
        ang = rng.uniform(-np.pi, np.pi, batch)
        targets[:, 0] += 1.5 * np.cos(ang)
        targets[:, 1] += 1.5 * np.sin(ang)
        steps = 0
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            steps += steer.steer(starts, targets).total_steps
        wall = time.perf_counter() - t0
        emit(measure="steps_per_s", scene=scene_name, robot=robot_name, batch=batch, steps=steps, value=steps / wall)


def peak_rss(scene: str, robot: str, seconds: float) -> None:
    from cbf_ompl.ompl_edge.setups import seed_ompl

    ss, planner = _setup(scene, robot, True)
    seed_ompl(1)
    ss.solve(seconds)
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    emit(measure="peak_rss_mb", scene=scene, robot=robot, seconds=seconds, vertices=planner.vertices, value=kb / 1024)


def _core_steps(scene: Any, robot_name: str, seconds: float) -> dict[str, Any]:
    """Exploratory steering steps per second inside the core on ``scene`` (1.5 m pairs, one trajectory at a time)."""
    import cbf_ompl
    from cbf_ompl.native._core import _testing

    robot = cbf_ompl.make_robot(robot_name)
    core = cbf_ompl.ExploratorySteering(robot, scene.barriers()).core
    if core is None:
        return {"error": f"no native core for {robot_name}", "value": None}
    rng = np.random.default_rng(0)
    (x0, x1), (y0, y1) = scene.bounds
    c = np.zeros((4000, robot.state_dim))
    c[:, 0], c[:, 1] = rng.uniform(x0, x1, 4000), rng.uniform(y0, y1, 4000)
    starts = np.ascontiguousarray(c[scene.is_free(c[:, :2])][:1000])
    targets = starts.copy()
    ang = rng.uniform(-np.pi, np.pi, len(starts))
    targets[:, 0] += 1.5 * np.cos(ang)
    targets[:, 1] += 1.5 * np.sin(ang)
    steps, sec, cpu = 0, 0.0, 0.0
    while sec < seconds:
        n, t, c = _testing.time_explore(core, starts, targets, 1000)
        steps += n
        sec += t
        cpu += c
    return {"steps": steps, "seconds": sec, "cpu_seconds": cpu, "per_cpu_s": steps / cpu, "value": steps / sec}


def _cull_times(scene: Any, robot_name: str, reach: float, calls: int = 20000) -> dict[str, Any]:
    """CPU microseconds per obstacle culling (the core's ``_testing.kept_barriers``, one call from Python each),
    through the shape grid and by the linear scan over every shape, interleaved in blocks of 500 calls."""
    import cbf_ompl
    from cbf_ompl.native._core import _testing

    core = cbf_ompl.ExploratorySteering(cbf_ompl.make_robot(robot_name), scene.barriers()).core
    (x0, x1), (y0, y1) = scene.bounds
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(x0, x1, calls), rng.uniform(y0, y1, calls)]).tolist()
    cpu = {False: 0.0, True: 0.0}
    kept = 0
    for b in range(0, calls, 500):
        for brute in (False, True):
            t0 = time.process_time()
            for x, y in pts[b : b + 500]:
                _testing.kept_barriers(core, (x, y), reach, brute)
            cpu[brute] += time.process_time() - t0
    for x, y in pts[:1000]:
        kept += len(_testing.kept_barriers(core, (x, y), reach)["ellipse"])
    return {"reach": reach, "grid_us": 1e6 * cpu[False] / calls, "linear_scan_us": 1e6 * cpu[True] / calls,
            "mean_kept": kept / 1000}


def core_steps_per_second(scene_name: str, robot_name: str, seconds: float) -> None:
    """Target 5: exploratory steering steps per second inside the core (1.5 m pairs, one trajectory at a time)."""
    import cbf_ompl

    r = _core_steps(cbf_ompl.load_scene(scene_name), robot_name, seconds)
    emit(measure="core_steps_per_s", scene=scene_name, robot=robot_name, **r)


def _rrtstar_run(scene: Any, robot_name: str, seconds: float, seed: int) -> dict[str, Any]:
    """og.RRTstar on the scene's geometric setup: vertices per second and best cost."""
    from ompl import base as ob
    from ompl import geometric as og

    import cbf_ompl
    from cbf_ompl.ompl_edge.setups import seed_ompl

    ss = cbf_ompl.make_geometric_setup(scene, cbf_ompl.make_robot(robot_name))
    rrt = og.RRTstar(ss.getSpaceInformation())
    ss.setPlanner(rrt)
    seed_ompl(seed)
    t0 = time.perf_counter()
    ss.solve(seconds)
    wall = time.perf_counter() - t0
    pd = ob.PlannerData(ss.getSpaceInformation())
    rrt.getPlannerData(pd)
    pdef = ss.getProblemDefinition()
    cost = ss.getSolutionPath().cost(ss.getOptimizationObjective()).value() if pdef.hasExactSolution() else None
    return {"planner": "RRTstar", "seconds": wall, "vertices": pd.numVertices(), "value": pd.numVertices() / wall,
            "best_cost": cost}


def _ours_run(scene: Any, robot_name: str, seconds: float, seed: int, adaptive: bool) -> dict[str, Any]:
    import cbf_ompl
    from cbf_ompl.ompl_edge.setups import seed_ompl

    robot = cbf_ompl.make_robot(robot_name)
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    planner = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot, adaptive=adaptive)
    ss.setPlanner(planner)
    seed_ompl(seed)
    t0 = time.perf_counter()
    ss.solve(seconds)
    wall = time.perf_counter() - t0
    cost = planner.best_cost
    return {"planner": planner.getName(), "seconds": wall, "vertices": planner.vertices,
            "value": planner.vertices / wall, "best_cost": None if math.isinf(cost) else cost}


def side_by_side(scene_name: str, robot_name: str, seconds: float, seed: int = 1) -> None:
    """Targets 1 and 2: our two planners and og.RRTstar, same problem, same seed, one run."""
    import cbf_ompl

    scene = cbf_ompl.load_scene(scene_name)
    runs = [_ours_run(scene, robot_name, seconds, seed, False), _ours_run(scene, robot_name, seconds, seed, True),
            _rrtstar_run(scene, robot_name, seconds, seed)]
    for r in runs:
        emit(measure="side_by_side", scene=scene_name, robot=robot_name, seed=seed, **r)


def circle_field_scene(n: int = 5000, size: float = 100.0, seed: int = 0) -> Any:
    """Target 4's scene: ``n`` circles of radius 0.2-0.6 m in a ``size`` m square, start and goal corners kept free."""
    import cbf_ompl
    from cbf_ompl.geometry.shapes.ellipse import Ellipse

    rng = np.random.default_rng(seed)
    start, goal = (2.0, 2.0), (size - 2.0, size - 2.0)
    obstacles = []
    while len(obstacles) < n:
        c = rng.uniform(0.0, size, 2)
        r = float(rng.uniform(0.2, 0.6))
        if min(math.dist(c, start), math.dist(c, goal)) > r + 1.5:
            obstacles.append(Ellipse.circle((float(c[0]), float(c[1])), r))
    return cbf_ompl.Scene(bounds=((0.0, size), (0.0, size)), obstacles=tuple(obstacles), robot_radius=0.1,
                          start=start, goal=goal, goal_radius=2.0)


def circle_field(robot_name: str, seconds: float) -> None:
    """Target 4 on :func:`circle_field_scene`; then the core's own steering speed there (the obstacle culling's share)."""
    scene = circle_field_scene()
    r = _ours_run(scene, robot_name, seconds, 1, False)
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    emit(measure="circle_field", robot=robot_name, circles=5000, peak_rss_mb=kb / 1024, **r)
    emit(measure="circle_field_core_steps_per_s", robot=robot_name, circles=5000,
         **_core_steps(scene, robot_name, min(seconds, 3.0)))
    for reach in (1.5, 5.0):
        emit(measure="circle_field_cull_cpu_us", robot=robot_name, circles=5000, **_cull_times(scene, robot_name, reach))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="paper")
    ap.add_argument("--robot", default="unicycle")
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    ap.add_argument("--seeds", type=int, default=5, help="seeds of the time-to-cost measurement (target 3: 5)")
    ap.add_argument(
        "--only",
        default=",".join(MEASURES),
        help=f"comma-separated subset of {','.join(MEASURES)} (default: all, in this order)",
    )
    a = ap.parse_args(argv)
    chosen = [m.strip() for m in a.only.split(",") if m.strip()]
    unknown = sorted(set(chosen) - set(MEASURES))
    if unknown:
        ap.error(f"--only: unknown measurement(s) {', '.join(unknown)}; choose from {', '.join(MEASURES)}")
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_ERROR)
    q = a.quick
    runs: dict[str, Callable[[], None]] = {
        "steps": lambda: steps_per_second(a.scene, a.robot, 1.0 if q else 3.0),
        "vertices": lambda: vertices_per_second(a.scene, a.robot, 3.0 if q else 10.0),
        "first": lambda: first_solution(a.scene, a.robot, 3 if q else 10, 5.0 if q else 10.0),
        "cost": lambda: time_to_cost(a.scene, a.robot, 5.0 if q else 30.0, 5.0 if q else 30.0, 1 if q else a.seeds),
        "rss": lambda: peak_rss(a.scene, a.robot, 5.0 if q else 60.0),
        "core": lambda: core_steps_per_second(a.scene, a.robot, 1.0 if q else 3.0),
        "side": lambda: side_by_side(a.scene, a.robot, 3.0 if q else (5.0 if a.robot == "double-integrator" else 10.0)),
        "circles": lambda: circle_field(a.robot, 3.0 if q else 10.0),
    }
    for m in MEASURES:
        if m in chosen:
            runs[m]()
    return 0


if __name__ == "__main__":
    sys.exit(main())
