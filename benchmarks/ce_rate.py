"""Vertices per CPU second of CBF-RRT* and Adaptive CBF-RRT* (core and numpy CE) at a fixed iteration count.

On a loaded machine the wall-clock rate of ``perf.py --only vertices``
follows the share of the CPU each run gets; a fixed iteration count and the
process's CPU time compare the planners' work instead. Three planners on one
scene, one seed, in one process: CBF-RRT*, Adaptive CBF-RRT* with its
cross-entropy sampler in the core (``NativeCrossEntropy``), and Adaptive
CBF-RRT* with the numpy sampler queued from Python (the path before issue 24
item 3; forced by making ``native_cross_entropy`` return None). One JSON
line each::

    nice -n 10 python -B benchmarks/ce_rate.py [--iterations 15000] [--scene paper] [--robot unicycle]

``--sampler`` times the core sampler alone instead: 2,400 synthetic goal
trajectories of 450 states (unicycle bounds of ``paper``) added through the
binding, without re-estimates and with the default one every 5, microseconds
per trajectory (CPU time, the Python call included).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from ompl import base as ob
from ompl import util as ou

import cbf_ompl.planning.planner as planner_module
from cbf_ompl.ompl_edge.setups import seed_ompl

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from perf import _setup  # noqa: E402


def sampler_only() -> None:
    """The core sampler's cost per goal trajectory (see the module docstring)."""
    import math

    import numpy as np

    from cbf_ompl.planning.cross_entropy_estimator import CrossEntropyEstimator
    from cbf_ompl.planning.native_cross_entropy import NativeCrossEntropy

    low, high = np.array([-1.0, -1.0, -math.pi]), np.array([18.0, 18.0, math.pi])
    rng = np.random.default_rng(0)
    line = np.linspace(0.0, 17.0, 450)
    trajs = [np.ascontiguousarray(np.column_stack([line, line + rng.normal(0.0, 0.5), np.zeros(450)]))
             for _ in range(2400)]
    costs = rng.uniform(17.0, 30.0, len(trajs))
    for n_v in (10**6, 5):
        est = CrossEntropyEstimator(low, high, (2,), np.random.default_rng(0), density_probability=0.3,
                                    freeze=False, n_v=n_v)
        core = NativeCrossEntropy(est, 1).core
        c0 = time.process_time()
        for q, c in zip(trajs, costs):
            core.add(q, float(c))
        cpu = time.process_time() - c0
        print(json.dumps({"measure": "core_ce_add", "n_v": n_v, "trajectories": len(trajs),
                          "adaptations": core.adaptations, "us_per_trajectory": round(cpu / len(trajs) * 1e6, 1)}))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=15000)
    ap.add_argument("--scene", default="paper")
    ap.add_argument("--robot", default="unicycle")
    ap.add_argument("--sampler", action="store_true", help="time the core sampler alone")
    a = ap.parse_args()
    if a.sampler:
        sampler_only()
        return 0
    ou.setLogLevel(ou.LOG_ERROR)
    in_core = planner_module.native_cross_entropy
    for name, adaptive, core_ce in (("CBFRRTstar", False, True), ("AdaptiveCBFRRTstar (core CE)", True, True),
                                    ("AdaptiveCBFRRTstar (numpy CE)", True, False)):
        planner_module.native_cross_entropy = in_core if core_ce else (lambda vss, si: None)
        ss, planner = _setup(a.scene, a.robot, adaptive)
        seed_ompl(1)
        planner.set_param("max_iterations", a.iterations)
        c0, t0 = time.process_time(), time.perf_counter()
        ss.solve(ob.timedPlannerTerminationCondition(3600.0))
        cpu, wall = time.process_time() - c0, time.perf_counter() - t0
        s = planner.statistics()
        print(json.dumps({
            "planner": name, "sampler": type(planner.sampler).__name__, "iterations": planner.iterations,
            "vertices": planner.vertices, "cpu_s": round(cpu, 3), "vertices_per_cpu_s": round(planner.vertices / cpu),
            "vertices_per_wall_s": round(planner.vertices / wall), "qp_solves_per_iteration":
            round(s["qp_solves"] / planner.iterations, 1), "goal_trajectories": s["goal_trajectories"],
            "tree_cost": round(s["tree_cost"], 3),
        }), flush=True)
    planner_module.native_cross_entropy = in_core
    return 0


if __name__ == "__main__":
    sys.exit(main())
