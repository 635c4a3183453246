r"""Cost of one free-space query of the stock planners' OMPL edge, numpy against the core.

On a scene (default the built-in ``columns3d``) draws ``--count`` random
reference points and segments (length ~ ``--step`` m) and times, per call:
the setup's ``si.isValid`` and ``si.checkMotion`` (the scene's native
point and segment queries, ``Scene.native_scene()``), and the numpy
``BarrierSet.is_safe`` / ``segment_is_safe`` asked for one point or segment
(the reference the queries replace). Prints one JSON line::

    nice -n 10 python benchmarks/free_space.py --scene columns3d --robot double-integrator
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from cbf_ompl.app.planners import build
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.robots import robot_for_scene


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scene", default="columns3d")
    parser.add_argument("--robot", default="double-integrator")
    parser.add_argument("--count", type=int, default=300)
    parser.add_argument("--step", type=float, default=0.3)
    args = parser.parse_args(argv)
    scene = load_scene(args.scene)
    robot = robot_for_scene(args.robot, scene)
    setup, _ = build("rrt", scene, robot, seed=1)
    si = setup.getSpaceInformation()
    rng = np.random.default_rng(0)
    b = np.asarray(scene.bounds, dtype=float)
    p0 = rng.uniform(b[:, 0], b[:, 1], (args.count, scene.dim))
    p1 = p0 + args.step * rng.standard_normal(p0.shape) / np.sqrt(scene.dim)
    # States written once, so that only the queries are timed.
    s0 = [si.allocState() for _ in range(args.count)]
    s1 = [si.allocState() for _ in range(args.count)]
    q = np.zeros(robot.state_dim)
    for i in range(args.count):
        q[: scene.dim] = p0[i]
        robot.state_to_ompl(q, s0[i])
        q[: scene.dim] = p1[i]
        robot.state_to_ompl(q, s1[i])

    oracle = scene.barriers()

    def per_call(fn) -> float:
        t = time.perf_counter()
        for i in range(args.count):
            fn(i)
        return (time.perf_counter() - t) / args.count * 1e6

    out = {
        "scene": scene.name,
        "obstacles": len(scene.obstacles),
        "robot": robot.name,
        "count": args.count,
        "isValid_us": per_call(lambda i: si.isValid(s0[i])),
        "checkMotion_us": per_call(lambda i: si.checkMotion(s0[i], s1[i])),
        "numpy_is_safe_us": per_call(lambda i: oracle.is_safe(p0[i : i + 1])),
        "numpy_segment_is_safe_us": per_call(lambda i: oracle.segment_is_safe(p0[i : i + 1], p1[i : i + 1])),
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
