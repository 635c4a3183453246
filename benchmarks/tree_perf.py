"""Speed of the native search tree: neighbour queries and planner iterations.

Two measurements, one JSON line per result:

1. ``query``: nearest and near (radius) queries of the native k-d forest
   (:class:`cbf_ompl.planning.tree.SearchTree`) against the numpy expressions the
   planner used before it (squared distances to every vertex with
   ``np.einsum``, goal leaves masked, ``np.argmin`` / ``np.flatnonzero``),
   at 1k, 10k and 100k vertices uniform in the ``paper`` scene's bounds.
   The near radius is the planner's rule
   :math:`r = \\min(\\lambda(\\log n/n)^{1/(d+1)}, \\eta)` with the defaults
   (:math:`\\lambda = 6`, :math:`\\eta = 1.5`, :math:`d = 3`). Each figure is
   the mean over ``--queries`` random query points; the results of both are
   compared (they must be identical). Query times are CPU time
   (``time.process_time``) per query, best of 5 interleaved rounds, Python
   call overhead included; ``build_s`` is the CPU time of inserting all
   vertices one by one through the Python wrapper.
2. ``planner``: CBF-RRT* on ``paper`` with the unicycle, once for a fixed
   iteration count (``max_iterations``) and once for ``--seconds`` seconds,
   and og.RRTstar on the same geometric setup for the same time, in one run:
   iterations and vertices per wall-clock second, and iterations per CPU
   second (``time.process_time``) for ours. ``--baseline MODULE`` runs an
   older planner (the file ``cbf_ompl/planning/planner.py`` of an older commit,
   saved as a module of the package) in the same run, interleaved, so that
   before and after see the same machine load.

Usage (the machine is shared: run it niced and say so with the numbers)::

    nice -n 10 python benchmarks/tree_perf.py
    nice -n 10 python benchmarks/tree_perf.py --only planner --iterations 1500 --seconds 10
    git show 4a84d20:cbf_ompl/planning/planner.py > cbf_ompl/_planner_before.py
    nice -n 10 python benchmarks/tree_perf.py --only planner --baseline cbf_ompl._planner_before
"""

from __future__ import annotations

import argparse
import json
import math
import time
from typing import Any

import numpy as np


def emit(**rec: Any) -> None:
    print(json.dumps(rec), flush=True)


def _numpy_nearest(P: np.ndarray, goal: np.ndarray, q: np.ndarray) -> tuple[int, float]:
    d2 = np.einsum("ij,ij->i", P - q, P - q)
    d2[goal] = np.inf
    i = int(np.argmin(d2))
    return i, float(d2[i])


def _numpy_near(P: np.ndarray, goal: np.ndarray, q: np.ndarray, r: float) -> np.ndarray:
    dn = np.einsum("ij,ij->i", P - q, P - q)
    dn[goal] = np.inf
    return np.flatnonzero(dn <= r * r)


def query_speed(sizes: list[int], queries: int, seed: int, rounds: int = 5) -> None:
    import cbf_ompl
    from cbf_ompl.planning.tree import SearchTree, near_radius

    scene = cbf_ompl.load_scene("paper")
    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
    rng = np.random.default_rng(seed)
    for n in sizes:
        X = np.zeros((n, 3))
        X[:, 0] = rng.uniform(x_lo, x_hi, n)
        X[:, 1] = rng.uniform(y_lo, y_hi, n)
        tree = SearchTree(3, 2)
        t0 = time.process_time()
        tree.add_root(X[0])
        edge = (np.zeros((2, 3)), np.zeros((1, 2)), np.zeros(1))
        for i in range(1, n):
            tree.add_vertex(X[i], i - 1, 0.0, edge, False, 0.0)
        build = time.process_time() - t0
        P = np.ascontiguousarray(X[:, :2])
        goal = np.zeros(n, dtype=bool)
        Q = np.column_stack([rng.uniform(x_lo, x_hi, queries), rng.uniform(y_lo, y_hi, queries)])
        r = near_radius(n, 3, 6.0, 1.5)
        methods = {
            "native_nearest": lambda q: tree.nearest(q),
            "numpy_nearest": lambda q: _numpy_nearest(P, goal, q),
            "native_near": lambda q: tree.near(q, r)[0],
            "numpy_near": lambda q: _numpy_near(P, goal, q, r),
        }
        results: dict[str, list[Any]] = {name: [fn(q) for q in Q] for name, fn in methods.items()}
        # CPU time (not wall) of each method, in interleaved rounds, best
        # round kept: the machine is shared, and waiting for a core is not
        # the query's cost.
        timings: dict[str, float] = {name: math.inf for name in methods}
        for _ in range(rounds):
            for name, fn in methods.items():
                t0 = time.process_time()
                for q in Q:
                    fn(q)
                timings[name] = min(timings[name], (time.process_time() - t0) / queries)
        same_nearest = all(a[0] == b[0] for a, b in zip(results["native_nearest"], results["numpy_nearest"]))
        same_near = all(np.array_equal(a, b) for a, b in zip(results["native_near"], results["numpy_near"]))
        emit(
            measure="query",
            vertices=n,
            queries=queries,
            radius=r,
            build_cpu_s=round(build, 4),
            **{f"{k}_us": round(v * 1e6, 2) for k, v in timings.items()},
            nearest_speedup=round(timings["numpy_nearest"] / timings["native_nearest"], 1),
            near_speedup=round(timings["numpy_near"] / timings["native_near"], 1),
            identical=bool(same_nearest and same_near),
        )


def _rrtstar(seconds: float, seed: int) -> dict[str, Any]:
    from ompl import base as ob
    from ompl import geometric as og

    import cbf_ompl
    from cbf_ompl.ompl_edge.setups import seed_ompl

    scene = cbf_ompl.load_scene("paper")
    robot = cbf_ompl.make_robot("unicycle")
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    rrt = og.RRTstar(ss.getSpaceInformation())
    ss.setPlanner(rrt)
    seed_ompl(seed)
    t0 = time.perf_counter()
    ss.solve(seconds)
    wall = time.perf_counter() - t0
    pd = ob.PlannerData(ss.getSpaceInformation())
    ss.getPlannerData(pd)
    return {"wall_s": wall, "iterations": int(rrt.numIterations()), "vertices": int(pd.numVertices())}


def _ours(planner_cls: Any, seconds: float, iterations: int, seed: int) -> dict[str, Any]:
    import cbf_ompl
    from cbf_ompl.ompl_edge.setups import seed_ompl

    scene = cbf_ompl.load_scene("paper")
    robot = cbf_ompl.make_robot("unicycle")
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    planner = planner_cls(ss.getSpaceInformation(), scene, robot, max_iterations=iterations)
    ss.setPlanner(planner)
    seed_ompl(seed)
    c0, t0 = time.process_time(), time.perf_counter()
    ss.solve(seconds)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "iterations": planner.iterations,
        "vertices": planner.vertices,
        "best_cost": planner.best_cost if math.isfinite(planner.best_cost) else None,
    }


def planner_speed(iterations: int, seconds: float, seed: int, baseline: str | None) -> None:
    import importlib

    import cbf_ompl

    classes = {"CBFRRTstar": cbf_ompl.CBFRRTstar}
    if baseline:
        # The planner of an older commit, measured in the same run (same load).
        classes = {"CBFRRTstar_baseline": importlib.import_module(baseline).CBFRRTstar, **classes}
    runs: list[tuple[str, dict[str, Any]]] = []
    for name, cls in classes.items():
        runs.append((f"{name}_{iterations}_iterations", _ours(cls, 1e6, iterations, seed)))
    for name, cls in classes.items():
        runs.append((f"{name}_{seconds:g}s", _ours(cls, seconds, 0, seed)))
    runs.append((f"og.RRTstar_{seconds:g}s", _rrtstar(seconds, seed)))
    for name, r in runs:
        emit(
            measure="planner",
            run=name,
            scene="paper",
            robot="unicycle",
            seed=seed,
            **{k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()},
            iterations_per_s=round(r["iterations"] / r["wall_s"], 1),
            vertices_per_s=round(r["vertices"] / r["wall_s"], 1),
            **({"iterations_per_cpu_s": round(r["iterations"] / r["cpu_s"], 1)} if "cpu_s" in r else {}),
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default="query,planner", help="comma list of: query, planner")
    ap.add_argument("--sizes", default="1000,10000,100000")
    ap.add_argument("--queries", type=int, default=500)
    ap.add_argument("--iterations", type=int, default=1500)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--baseline",
        default=None,
        help="module with an older CBFRRTstar to measure in the same run, e.g. cbf_ompl._planner_before "
        "(git show COMMIT:cbf_ompl/planning/planner.py > cbf_ompl/_planner_before.py)",
    )
    args = ap.parse_args()
    only = set(args.only.split(","))
    if "query" in only:
        query_speed([int(s) for s in args.sizes.split(",")], args.queries, args.seed)
    if "planner" in only:
        planner_speed(args.iterations, args.seconds, args.seed, args.baseline)


if __name__ == "__main__":
    main()
