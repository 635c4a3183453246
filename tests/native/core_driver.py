"""Drive the whole native core with random scenes: steering, QP, tree and planner loop.

Run by ``tools/sanitize_core.sh`` with a core built under AddressSanitizer
and UBSan (``--core PATH`` loads that ``_core`` shared object in place of the
installed one, before :mod:`cbf_ompl` is imported), and by
``tests/test_core_driver.py`` with the installed core on a few scenes.

For every robot (single integrator, unicycle, double integrator), every
random scene (ellipses and circles of random size, orientation and place, the
bounds' half-planes, sometimes the paper's inflation) and the ``office`` map
scene, it plans with CBF-RRT*, Adaptive CBF-RRT* (with the path shortcut)
and CBF-RRT, iteration-bounded, a third of the runs with the paper's CLF and
the plan as exact steering's reference, through OMPL's SimpleSetup, and checks that
the native loop ran, that every tree edge and the returned path pass the
independent verifier, and that the path passes OMPL's ``check()``. It also
calls the steering objects' exploratory, exact and safe-step entry points
directly on random pairs. The 3-D robots (``SingleIntegrator3DSteering``,
``Unicycle3DSteering``, ``DoubleIntegrator3DSteering`` and their planners) are
driven straight through the core's bindings on random ellipsoid scenes
(``tests/native/core3d.py``), every trajectory and tree edge checked by its
independent safety check. Any failure raises; a sanitizer report aborts the
process.

Usage::

    python tests/native/core_driver.py [--core PATH] [--scenes N] [--iterations N] [--seed S]
"""

from __future__ import annotations

import argparse
import importlib.machinery
import importlib.util
import math
import os
import sys
import time


def load_core(path: str) -> None:
    """Make ``cbf_ompl.native._core`` the extension module at ``path``.

    The module is created from the file and put into :data:`sys.modules`
    before the package is imported, so ``cbf_ompl/native/__init__.py``'s
    ``from . import _core`` finds it there and never asks the editable
    install's redirect finder (which would load the venv's build).
    """
    name = "cbf_ompl.native._core"
    if "cbf_ompl" in sys.modules:
        raise RuntimeError("load_core must run before cbf_ompl is imported")
    loader = importlib.machinery.ExtensionFileLoader(name, path)
    spec = importlib.util.spec_from_file_location(name, path, loader=loader)
    assert spec is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    loader.exec_module(module)


def random_scene(rng, k: int):
    from cbf_ompl import Ellipse, Scene

    size = float(rng.uniform(8.0, 25.0))
    obstacles = []
    for _ in range(int(rng.integers(1, 40))):
        c = rng.uniform(0.0, size, 2)
        if math.hypot(*(c - 1.0)) < 2.0 or math.hypot(*(c - (size - 1.0))) < 2.0:
            continue
        if rng.random() < 0.4:
            obstacles.append(Ellipse(kind="circle", center=tuple(c), semi_axes=(r := float(rng.uniform(0.1, 1.5)), r)))
        else:
            a, b = rng.uniform(0.05, 2.0, 2)
            obstacles.append(
                Ellipse(kind="ellipse", center=tuple(c), semi_axes=(float(a), float(b)), angle_deg=float(rng.uniform(0, 180)))
            )
    return Scene(
        name=f"random-{k}",
        bounds=((0.0, size), (0.0, size)),
        start=(1.0, 1.0),
        goal=(size - 1.0, size - 1.0),
        goal_radius=float(rng.uniform(0.3, 1.5)),
        obstacles=tuple(obstacles),
        robot_radius=float(rng.uniform(0.0, 0.3)),
        inflation=str(rng.choice(["contain", "contain", "paper"])),
    )


def plan_and_check(scene, robot_name: str, planner_name: str, iterations: int, seed: int) -> dict:
    import numpy as np

    from cbf_ompl import make_robot, verify_path
    from cbf_ompl.app.planners import build

    robot = make_robot(robot_name)
    # Every third run with the other exact-steering options (the paper's CLF, the plan as reference).
    other = {"clf": "paper", "exact_reference": "plan", "goal_any_vertex": True} if seed % 3 == 0 else {}
    params = {"max_iterations": iterations, **other}
    setup, planner = build(planner_name, scene, robot, seed=seed, params=params)
    status = setup.solve(120.0)
    if not planner.native_loop and str(status) not in ("Invalid start", "Invalid goal"):
        raise AssertionError(f"{planner_name} on {scene.name} with {robot_name} did not run the native loop")
    tree = planner._tree  # noqa: SLF001 - the driver checks every edge
    for v in range(1, len(tree)):
        states, controls, _ = tree.edge(v)
        if scene.inflation == "paper":
            # The paper's ellipses under-approximate the robot's footprint, so the
            # footprint verifier may flag what the barriers allow by design
            # (app/verify.py); the claim for this preset is its own barriers'.
            pts = robot.position(np.asarray(states, dtype=float))
            if not (scene.is_free(pts).all() and scene.segment_free(pts[:-1], pts[1:]).all()):
                raise AssertionError(f"edge {v} leaves the paper-inflated free space ({planner_name}, {robot_name}, seed {seed})")
            continue
        report = verify_path(states, scene, robot, controls)
        if not report.safe:
            raise AssertionError(f"unsafe edge {v} ({planner_name}, {robot_name}, {scene.name}, seed {seed}): {report}")
    solved = bool(setup.haveSolutionPath())
    if solved:
        path = setup.getSolutionPath()
        if not path.check():
            raise AssertionError(f"OMPL's check() refused the path ({planner_name}, {robot_name}, {scene.name})")
    return {"vertices": len(tree), "solved": solved, "status": str(status)}


def plan_moving_and_check(scene_name: str, robot_name: str, planner_name: str, iterations: int, seed: int) -> dict:
    """A built-in moving scene in OMPL's space-time setup: every tree edge verified at its own times."""
    import numpy as np

    from cbf_ompl import load_scene, verify_path
    from cbf_ompl.app.planners import build
    from cbf_ompl.robots import robot_for_scene
    from cbf_ompl.steering import ExploratorySteering

    scene = load_scene(scene_name)
    robot = robot_for_scene(robot_name, scene)
    setup, planner = build(planner_name, scene, robot, seed=seed, params={"max_iterations": iterations})
    status = setup.solve(120.0)
    if not planner.native_loop:
        raise AssertionError(f"{planner_name} on {scene_name} with {robot_name} did not run the native loop")
    tree, times, parents = planner._tree, planner.tree_times(), planner.tree_parents()  # noqa: SLF001
    for v in range(1, len(tree)):
        states, _, durations = tree.edge(v)
        t = [float(times[parents[v]])]
        for d in durations:  # the time rule: sequential sums from the parent's arrival time
            t.append(t[-1] + float(d))
        report = verify_path(np.asarray(states, dtype=float), scene, robot, times=np.asarray(t))
        if not report.safe:
            raise AssertionError(f"unsafe edge {v} at its times ({planner_name}, {robot_name}, {scene_name}): {report}")
    solved = bool(setup.haveSolutionPath())
    if solved and not setup.getSolutionPath().check():
        raise AssertionError(f"OMPL's check() refused the space-time path ({planner_name}, {robot_name}, {scene_name})")
    # The steering entry points with per-lane start times, straight into the core.
    steer = ExploratorySteering(robot, scene.barriers())
    assert steer.core is not None, "steering is not on the core"
    q = np.repeat(robot.start_state(scene)[None, :], 8, axis=0)
    goal = q.copy()
    goal[:, : scene.dim] = np.asarray(scene.goal)
    steer.steer(q, goal, t0=np.linspace(0.0, 20.0, 8))
    return {"vertices": len(tree), "solved": solved, "status": str(status)}


def poke_steering(scene, robot_name: str, rng) -> int:
    """Exploratory and exact steering and single safe steps on random pairs, straight into the core."""
    import numpy as np

    from cbf_ompl import make_robot
    from cbf_ompl.steering import ExactSteering, ExploratorySteering

    robot = make_robot(robot_name)
    barriers = scene.barriers()
    explore = ExploratorySteering(robot, barriers)
    exact = ExactSteering(robot, barriers)
    assert explore.core is not None and exact.core is not None, "steering is not on the core"
    (x0, x1), (y0, y1) = scene.bounds
    n = 64
    x = np.repeat(scene.start_state(robot.state_dim)[None, :], 4 * n, axis=0)
    x[:, 0], x[:, 1] = rng.uniform(x0, x1, 4 * n), rng.uniform(y0, y1, 4 * n)
    x = x[np.asarray(scene.is_free(robot.position(x)), dtype=bool)][:n]
    targets = x.copy()
    targets[:, :2] += rng.normal(0.0, 2.0, (len(x), 2))
    explore.steer(x, targets)
    exact.steer(x, targets)
    explore.safe_step(x, rng.normal(0.0, 1.0, (len(x), robot.control_dim)))
    return len(x)


def drive_3d(robot_name: str, rng, iterations: int) -> dict:
    """The 3-D robots straight into the core: steering entry points on random pairs, then the 3-D planner
    loop, every trajectory and tree edge checked by ``core3d.assert_safe`` (scenes as the core's arrays)."""
    import numpy as np

    import core3d

    scene = core3d.random_scene(rng, int(rng.integers(0, 30)))
    core = core3d.make_core(robot_name, scene, margin=float(rng.choice([0.0, 0.0, 0.05])))
    starts = core3d.random_free_states(rng, robot_name, scene, 24)
    targets = core3d.random_free_states(rng, robot_name, scene, 24)
    targets[:12, :3] = np.clip(starts[:12, :3] + rng.normal(0.0, 1.5, (12, 3)), core3d.BOUNDS[:, 0], core3d.BOUNDS[:, 1])
    targets = np.ascontiguousarray(targets)
    opts = core3d._core.ExactOptions()
    opts.track_plan = bool(rng.integers(0, 2))
    opts.filtered_connection = bool(rng.integers(0, 2))
    offsets = rng.uniform(0.0, 2.0, 24)
    for arrays in (core.explore(starts, targets, 500),
                   core.exact(starts, targets, opts, offsets, offsets + rng.uniform(1.0, 20.0, 24), True)):
        for states, inputs, durations, _, _ in core3d.trajectories(arrays):
            core3d.assert_safe(robot_name, scene, states, inputs, durations)
    for q in starts[:8]:
        core.safe_step(q, np.ascontiguousarray(rng.normal(0.0, 1.0, core.control_dim)), 0.05)
    tree, planner = core3d.make_planner(robot_name, scene, seed=int(rng.integers(1, 2**31 - 1)))
    solutions = []
    while planner.iterations < iterations:  # a slice ends early at each solution
        done, _, found = planner.run(iterations - planner.iterations, 120.0)
        solutions.extend(found.tolist())
        if done == 0:
            break
    for v in range(1, len(tree)):
        es, ec, ed = tree.edge(v)
        core3d.assert_safe(robot_name, scene, np.asarray(es), np.asarray(ec), np.asarray(ed))
    return {"vertices": len(tree), "solved": len(solutions) > 0, "obstacles": len(scene["centers"])}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--core", help="a _core shared object to load in place of the installed one")
    parser.add_argument("--scenes", type=int, default=6, help="random scenes per robot")
    parser.add_argument("--iterations", type=int, default=250, help="iterations per planner run")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    if args.core:
        load_core(args.core)
    import numpy as np
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_ERROR)
    from cbf_ompl import load_scene
    from cbf_ompl.native import _core

    if args.core:
        # The sanitized build really is the one in use, and the sanitizer runtime is loaded.
        assert os.path.samefile(_core.__file__, args.core), (_core.__file__, args.core)
        with open("/proc/self/maps", encoding="ascii", errors="replace") as maps:
            assert "libasan" in maps.read(), "the AddressSanitizer runtime is not loaded"
    print(f"core: {_core.__file__}", flush=True)
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    runs = solved = 0
    planners = ("cbf-rrtstar", "adaptive-cbf-rrtstar-shortcut", "cbf-rrt")
    for robot_name in ("single-integrator", "unicycle", "double-integrator"):
        scenes = [random_scene(rng, k) for k in range(args.scenes)] + [load_scene("office")]
        for k, scene in enumerate(scenes):
            poke_steering(scene, robot_name, rng)
            planner_name = planners[k % len(planners)]
            out = plan_and_check(scene, robot_name, planner_name, args.iterations, int(rng.integers(1, 2**31 - 1)))
            runs += 1
            solved += out["solved"]
            print(f"{robot_name:18s} {scene.name:10s} {planner_name:30s} {out['status']:20s} {out['vertices']} vertices",
                  flush=True)
    for robot_name in ("single-integrator", "unicycle", "double-integrator"):
        for _ in range(args.scenes):
            out = drive_3d(robot_name, rng, args.iterations)
            runs += 1
            solved += out["solved"]
            print(f"{robot_name:18s} {'random-3d':10s} {'core planner (3-D)':30s} {out['obstacles']:3d} ellipsoids"
                  f"{'':9s} {out['vertices']} vertices", flush=True)
    for scene_name in ("corridor_crossing", "spheres3d_moving"):
        for k, robot_name in enumerate(("single-integrator", "unicycle", "double-integrator")):
            planner_name = planners[k % 2]
            out = plan_moving_and_check(scene_name, robot_name, planner_name, args.iterations, int(rng.integers(1, 2**31 - 1)))
            runs += 1
            solved += out["solved"]
            print(f"{robot_name:18s} {scene_name:10s} {planner_name:30s} {out['status']:20s} {out['vertices']} vertices"
                  " (moving, checked at its times)", flush=True)
    print(f"ok {runs} runs, {solved} with a path, {time.perf_counter() - t0:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
