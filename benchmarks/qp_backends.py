r"""Measure the QP backends on the planner's problem shapes.

Prints one JSON object per line and measurement::

    /work/venv/bin/python benchmarks/qp_backends.py            # latencies
    /work/venv/bin/python benchmarks/qp_backends.py --pitfalls # qpsolvers defaults

Latency mode reports the median (and 90th percentile) microseconds *per QP*
of ``QPProblem(...)`` construction plus ``backend.solve`` (validation,
solving, verification), for each backend, batch size ``N`` (1 and 64),
``n`` (2: CBF-QP, 3: CLF-CBF-QP) and ``m`` (5 and 30 rows). A line with
``"backend": "daqp.solve (bare)"`` is a plain loop over ``daqp.solve``
without any of this package's checks, to show their cost.

Two scenarios:

``trajectory``
    Each of the ``N`` slots drives a single integrator towards its own goal
    among ``m`` (CBF-QP) or ``m - 1`` (CLF-CBF-QP, plus the CLF row) discs,
    stepping with the DAQP solution, so consecutive problems of a slot are
    close, as in the planner. :math:`u \in [-1, 1]^2`, cost
    :math:`\|u - u_{ref}\|^2` (+ :math:`10 \delta^2`), CBF rows
    :math:`-2 (p - c_i)^\top u \le \alpha (\|p - c_i\|^2 - r_i^2)`, CLF row
    :math:`2 (p - g)^\top u - \delta \le -\gamma \|p - g\|^2`.
``random``
    Independent random feasible QPs with a box, the worst case for warm
    starts.

Pitfalls mode solves the trajectory problems with every qpsolvers solver at
its *default* settings and reports how often its claimed solutions are off
(versus DAQP) or infeasible, and how many of those this package's
verification rejects.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from collections.abc import Callable, Iterator
from ctypes import c_int
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cbf_ompl.qp import QPProblem, available_backends, get_backend

FloatArray = NDArray[np.float64]
Arrays = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]


def _discs(rng: np.random.Generator, count: int) -> tuple[FloatArray, FloatArray]:
    return rng.uniform(1.0, 9.0, (count, 2)), rng.uniform(0.3, 0.7, count)


def _free_points(rng: np.random.Generator, N: int, c: FloatArray, r: FloatArray) -> FloatArray:
    pts = np.empty((N, 2))
    for k in range(N):
        while True:
            p = rng.uniform(0.0, 10.0, 2)
            if np.all(np.linalg.norm(p - c, axis=1) > r + 0.1):
                pts[k] = p
                break
    return pts


def trajectory_batches(
    rng: np.random.Generator, N: int, n: int, m: int, steps: int, dt: float = 0.05
) -> list[Arrays]:
    """``steps`` consecutive batches of CBF-QPs (n = 2) or CLF-CBF-QPs (n = 3)."""
    n_obs = m if n == 2 else m - 1
    c, r = _discs(rng, n_obs)
    p = _free_points(rng, N, c, r)
    goal = _free_points(rng, N, c, r)
    alpha, gamma, w_delta = 1.0, 1.0, 10.0
    lb = np.full((N, n), -1.0)
    ub = np.full((N, n), 1.0)
    if n == 3:
        lb[:, 2], ub[:, 2] = -np.inf, np.inf
    daqp = get_backend("daqp")
    out: list[Arrays] = []
    for _ in range(steps):
        e = goal - p
        dist = np.linalg.norm(e, axis=1, keepdims=True)
        u_ref = e / np.maximum(dist, 1.0)
        d = p[:, None, :] - c[None, :, :]
        hval = np.einsum("kij,kij->ki", d, d) - r**2
        G = np.zeros((N, m, n))
        h = np.empty((N, m))
        G[:, :n_obs, :2] = -2.0 * d
        h[:, :n_obs] = alpha * hval
        P = np.tile(2.0 * np.eye(n), (N, 1, 1))
        q = np.zeros((N, n))
        q[:, :2] = -2.0 * u_ref
        if n == 3:
            P[:, 2, 2] = 2.0 * w_delta
            G[:, m - 1, :2] = -2.0 * e
            G[:, m - 1, 2] = -1.0
            h[:, m - 1] = -gamma * (dist[:, 0] ** 2)
        out.append((P, q, G, h, lb.copy(), ub.copy()))
        sol = daqp.solve(QPProblem(P, q, G, h, lb, ub))
        u = np.where(sol.found[:, None], sol.x[:, :2], 0.0)
        p = p + dt * u
        # A slot that reached its goal gets a new one, so the batch stays busy.
        done = np.linalg.norm(goal - p, axis=1) < 0.05
        if done.any():
            goal[done] = _free_points(rng, int(done.sum()), c, r)
    return out


def random_batches(rng: np.random.Generator, N: int, n: int, m: int, steps: int) -> list[Arrays]:
    """``steps`` independent batches of random feasible QPs with a box."""
    out: list[Arrays] = []
    for _ in range(steps):
        A = rng.standard_normal((N, n, n))
        P = A @ A.transpose(0, 2, 1) + 0.5 * np.eye(n)
        P = 0.5 * (P + P.transpose(0, 2, 1))
        q = 3.0 * rng.standard_normal((N, n))
        G = rng.standard_normal((N, m, n))
        x0 = rng.uniform(-0.5, 0.5, (N, n))
        h = np.einsum("kmn,kn->km", G, x0) + rng.uniform(0.05, 1.0, (N, m))
        lb = x0 - rng.uniform(0.1, 2.0, (N, n))
        ub = x0 + rng.uniform(0.1, 2.0, (N, n))
        out.append((P, q, G, h, lb, ub))
    return out


def _bare_daqp() -> Callable[[Arrays], Any]:
    import daqp

    def run(arrays: Arrays) -> None:
        P, q, G, h, lb, ub = arrays
        N = q.shape[0]
        upper = np.concatenate((ub, h), axis=1)
        lower = np.concatenate((lb, np.full(h.shape, -np.inf)), axis=1)
        sense = np.zeros(upper.shape[1], dtype=c_int)
        for k in range(N):
            daqp.solve(P[k], q[k], G[k], upper[k], lower[k], sense)

    return run


def _timed(
    run: Callable[[Arrays], Any], batches: list[Arrays], passes: int
) -> tuple[list[float], list[float]]:
    """Wall-clock and thread-CPU seconds of each call.

    CPU time is what to compare on a shared machine: other processes
    preempting this one inflate the wall time but not the CPU time.
    """
    run(batches[0])  # first call allocates workspaces
    wall: list[float] = []
    cpu: list[float] = []
    for _ in range(passes):
        for arrays in batches:
            c0 = time.thread_time()
            t0 = time.perf_counter()
            run(arrays)
            t1 = time.perf_counter()
            c1 = time.thread_time()
            wall.append(t1 - t0)
            cpu.append(c1 - c0)
    return wall, cpu


def latency(args: argparse.Namespace) -> Iterator[dict[str, Any]]:
    backends = args.backends or available_backends()
    for scenario in args.scenarios:
        for n in (2, 3):
            for m in (5, 30):
                for N in args.batches:
                    rng = np.random.default_rng(args.seed + 1000 * n + 10 * m + N)
                    steps = max(8, args.qps // N)
                    make = trajectory_batches if scenario == "trajectory" else random_batches
                    batches = make(rng, N, n, m, steps)
                    ref = [get_backend("daqp").solve(QPProblem(*b)) for b in batches]
                    for name in ["daqp.solve (bare)", *backends]:
                        if name == "daqp.solve (bare)":
                            run = _bare_daqp()
                            found_frac, err = None, None
                        else:
                            backend = get_backend(name)

                            def run(arrays: Arrays, backend: Any = backend) -> Any:
                                return backend.solve(QPProblem(*arrays))

                            sols = [run(b) for b in batches]
                            found = np.concatenate([s.found for s in sols])
                            found_frac = float(found.mean())
                            diffs = []
                            for s, r in zip(sols, ref, strict=True):
                                both = s.found & r.found
                                if both.any():
                                    diffs.append(np.abs(s.x[both] - r.x[both]).max())
                            err = float(max(diffs)) if diffs else None
                        # Slow backends get fewer passes so a run stays short.
                        passes = args.passes if not name.endswith(("proxqp", "osqp")) else 1
                        wall, cpu = _timed(run, batches, passes)
                        per_qp = sorted(t / N * 1e6 for t in wall)
                        cpu_qp = sorted(t / N * 1e6 for t in cpu)
                        yield {
                            "backend": name,
                            "scenario": scenario,
                            "N": N,
                            "n": n,
                            "m": m,
                            "median_us_per_qp": round(statistics.median(per_qp), 2),
                            "p90_us_per_qp": round(per_qp[int(0.9 * (len(per_qp) - 1))], 2),
                            "median_cpu_us_per_qp": round(statistics.median(cpu_qp), 2),
                            "batches_timed": len(wall),
                            "found_frac": found_frac,
                            "max_err_vs_daqp": err,
                        }


def pitfalls(args: argparse.Namespace) -> Iterator[dict[str, Any]]:
    import qpsolvers

    from cbf_ompl.qp.qpsolvers_backend import qpsolvers_backend_class

    for n, m in ((2, 5), (2, 30), (3, 30)):
        rng = np.random.default_rng(args.seed + 7 * n + m)
        batches = trajectory_batches(rng, 100, n, m, 10) + random_batches(rng, 100, n, m, 10)
        probs = [QPProblem(*b) for b in batches]
        ref = [get_backend("daqp").solve(p) for p in probs]
        for solver in qpsolvers.available_solvers:
            cls = qpsolvers_backend_class(solver, f"qpsolvers:{solver}")
            # Trust the solver's flag (no checks) to see what it claims ...
            trusting = cls(check_optimality=False, feasibility_tol=1e300)
            # ... and the default verification to see what reaches the caller.
            checked = cls()
            stats = {
                "claimed": 0,
                "wrong_1e-6": 0,
                "infeasible_1e-6": 0,
                "max_err": 0.0,
                "max_violation": 0.0,
                "passed_verification": 0,
                "wrong_after_verification": 0,
                "max_err_after_verification": 0.0,
                "missed_feasible": 0,
            }
            t0 = time.perf_counter()
            for prob, r in zip(probs, ref, strict=True):
                a = trusting.solve(prob)
                b = checked.solve(prob)
                ok = a.found & r.found
                stats["claimed"] += int(a.found.sum())
                stats["missed_feasible"] += int((r.found & ~a.found).sum())
                if ok.any():
                    e = np.abs(a.x[ok] - r.x[ok]).max(axis=1)
                    v = prob.constraint_violation(a.x)[ok]
                    stats["wrong_1e-6"] += int((e > 1e-6).sum())
                    stats["infeasible_1e-6"] += int((v > 1e-6).sum())
                    stats["max_err"] = max(stats["max_err"], float(e.max()))
                    stats["max_violation"] = max(stats["max_violation"], float(v.max()))
                okb = b.found & r.found
                stats["passed_verification"] += int(b.found.sum())
                if okb.any():
                    eb = np.abs(b.x[okb] - r.x[okb]).max(axis=1)
                    stats["wrong_after_verification"] += int((eb > 1e-6).sum())
                    stats["max_err_after_verification"] = max(
                        stats["max_err_after_verification"], float(eb.max())
                    )
            yield {
                "solver": solver,
                "settings": "qpsolvers defaults",
                "n": n,
                "m": m,
                "problems": sum(p.num_problems for p in probs),
                **stats,
                "seconds": round(time.perf_counter() - t0, 2),
            }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--backends", nargs="*", help="backend names (default: all available)")
    parser.add_argument("--batches", nargs="*", type=int, default=[1, 64])
    parser.add_argument(
        "--scenarios", nargs="*", default=["trajectory", "random"], choices=["trajectory", "random"]
    )
    parser.add_argument("--qps", type=int, default=2000, help="QPs per measurement (split into batches)")
    parser.add_argument("--passes", type=int, default=3, help="timed passes over the batches")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--pitfalls", action="store_true", help="report qpsolvers' default-settings accuracy instead"
    )
    args = parser.parse_args(argv)
    env = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": __import__("os").cpu_count(),
    }
    rows = pitfalls(args) if args.pitfalls else latency(args)
    for row in rows:
        print(json.dumps({**row, **env}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
