"""Vertices per CPU second of the native core's planner loop in 3-D (and the same scene recipe in 2-D).

A quick measurement, not the issue-23 target benchmark (``benchmarks/scene3d.py``
plans through OMPL's SimpleSetup with the whole shell): the core's
``...3DPlanner`` binding grows a CBF-RRT* tree straight from the arrays of a
random scene of 25 rotated ellipsoids in a 10 x 10 x 4 m box (ellipses in a
10 x 10 m square for 2-D), for a fixed number of iterations (so the tree is
the same on every run), and reports vertices over the process CPU time, the
best of ``--repeats`` runs (CPU time, not wall time: the machine is shared)::

    nice -n 10 python benchmarks/native3d_rate.py --iterations 2000 --repeats 3
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "native"))
import core3d  # noqa: E402

from cbf_ompl.native import _core  # noqa: E402

_2D = {
    "single-integrator": (_core.SingleIntegratorSteering, _core.SingleIntegratorPlanner, [1.0], 2),
    "double-integrator": (_core.DoubleIntegratorSteering, _core.DoubleIntegratorPlanner, core3d.DI_PARAMS, 4),
    "unicycle": (_core.UnicycleSteering, _core.UnicyclePlanner, core3d.UNICYCLE_PARAMS[:6], 3),
}


def planner_2d(robot: str, seed: int):
    """The 2-D analogue: 25 rotated ellipses (the 3-D recipe's x, y), the square's half-planes."""
    rng = np.random.default_rng(7)
    rows = []
    while len(rows) < 25:
        c, ax = rng.uniform(0.0, 10.0, 2), rng.uniform(0.2, 1.5, 2)
        if min(np.linalg.norm(c - 0.5), np.linalg.norm(c - 9.5)) < ax.max() + 0.6:
            continue
        t = rng.uniform(0.0, math.pi)
        R = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
        rows.append(np.concatenate([c, (R @ np.diag(ax**-2.0) @ R.T).ravel(), [ax.max() ** -2.0, ax.min() ** -2.0]]))
    planes = np.hstack([np.vstack([np.eye(2), -np.eye(2)]), [[10.0], [10.0], [0.0], [0.0]]])
    steering, planner, params, nx = _2D[robot]
    core = steering(params, {"ellipse": np.ascontiguousarray(rows), "half_plane": np.ascontiguousarray(planes)},
                    dt=0.05, alpha1=1.0, alpha2=1.0, margin=1e-8, clf_rate=2.0, slack_weight=1e3, max_backtracks=4)
    tree = _core.Tree(nx, 2, 2)
    q = np.zeros(nx)
    q[:2] = 0.5
    tree.add_root(q)
    cfg = _core.PlannerConfig()
    lo, hi = np.zeros(nx), np.zeros(nx)
    lo[:2], hi[:2] = 0.0, 10.0
    if robot == "unicycle":
        lo[2], hi[2] = -math.pi, math.pi
    cfg.sample_low, cfg.sample_high = lo.tolist(), hi.tolist()
    cfg.goal, cfg.goal_radius = [9.5, 9.5], 0.6
    cfg.exact.max_steps = 300
    return tree, planner(tree, core, core, cfg, seed)


def measure(dim: int, robot: str, iterations: int) -> tuple[int, float]:
    if dim == 3:
        tree, planner = core3d.make_planner(robot, core3d.random_scene(np.random.default_rng(7), 25), seed=3)
    else:
        tree, planner = planner_2d(robot, seed=3)
    c0 = time.process_time()
    while planner.iterations < iterations:
        planner.run(iterations - planner.iterations, 1e9)
    return len(tree), time.process_time() - c0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    for robot in ("single-integrator", "double-integrator", "unicycle"):
        for dim in (3, 2):
            runs = [measure(dim, robot, args.iterations) for _ in range(args.repeats)]
            vertices, cpu = runs[0][0], min(c for _, c in runs)
            print(f"{dim}-D {robot:18s} {args.iterations} iterations: {vertices} vertices, "
                  f"{cpu:.2f} CPU s (best of {args.repeats}): {vertices / cpu:.0f} vertices per CPU s", flush=True)


if __name__ == "__main__":
    main()
