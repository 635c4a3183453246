r"""Safe integration steps per second of the steering functions, per robot, backend and batch size.

For every robot (unicycle, single integrator, double integrator), steering
function (exploratory, exact), QP backend (``daqp``, ``proxqp`` and every
installed qpsolvers solver registered under its bare name, e.g.
``quadprog``) and batch size ``N`` (1, 16, 64, 256), the same seeded
(start, target) pairs on the built-in ``paper`` scene are steered and the
accepted integration steps are counted. ``N = 1`` is one trajectory at a
time; larger ``N`` are lockstep batches.

With ``daqp`` the built-in robots and barriers run on the native core
(``"path": "core"``); every size is then measured a second time on the
numpy reference path (``native=False``, ``"path": "numpy"``), which every
other backend always takes.

One JSON object per line and measurement on stdout::

    {"robot": ..., "steering": ..., "backend": ..., "N": ..., "path": ...,
     "steps": ..., "seconds": ..., "cpu_seconds": ..., "steps_per_s": ...,
     "clock": ..., "qp_fraction": ...}

``steps`` counts accepted integration steps (plus the exact planner's
terminal-connection pieces), ``seconds`` the wall time of the ``steer``
calls only, ``cpu_seconds`` the process time of the same calls
(``steps_per_s`` uses the wall time unless ``--clock cpu``, which suits a
shared, loaded machine), and ``qp_fraction`` the share of controller calls that needed
the QP backend (the rest were exact closed-form shortcuts). A short table
follows on stderr.

Usage::

    /work/venv/bin/python benchmarks/steering.py            # full run (several minutes)
    /work/venv/bin/python benchmarks/steering.py --quick    # fewer pairs, shorter horizons
    /work/venv/bin/python benchmarks/steering.py --clock cpu   # rates from CPU time
    /work/venv/bin/python benchmarks/steering.py --robots unicycle --backends daqp --sizes 1 64
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from cbf_ompl.qp import available_backends
from cbf_ompl.robots import DoubleIntegrator, Robot, Unicycle, make_robot
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.geometry.scene import Scene
from cbf_ompl.steering import ExactSteering, ExploratorySteering

ROBOTS = ("unicycle", "single-integrator", "double-integrator")
STEERINGS = {"exploratory": ExploratorySteering, "exact": ExactSteering}
SIZES = (1, 16, 64, 256)


def default_backends() -> list[str]:
    """``daqp``, ``proxqp`` and the installed qpsolvers solvers under their bare names."""
    avail = available_backends()
    out = [b for b in ("daqp", "proxqp") if b in avail]
    out += [b for b in avail if ":" not in b and b not in out]
    return out


@dataclass(frozen=True)
class Measurement:
    """One line of output."""

    robot: str
    steering: str
    backend: str
    N: int
    path: str
    steps: int
    seconds: float
    cpu_seconds: float
    qp_solves: int
    controller_calls: int
    clock: str = "wall"

    @property
    def steps_per_s(self) -> float:
        t = self.cpu_seconds if self.clock == "cpu" else self.seconds
        return self.steps / t if t > 0 else float("nan")

    @property
    def qp_fraction(self) -> float:
        return self.qp_solves / self.controller_calls if self.controller_calls else 0.0

    def record(self) -> dict[str, Any]:
        return {
            "robot": self.robot,
            "steering": self.steering,
            "backend": self.backend,
            "N": self.N,
            "path": self.path,
            "steps": self.steps,
            "seconds": round(self.seconds, 6),
            "cpu_seconds": round(self.cpu_seconds, 6),
            "steps_per_s": round(self.steps_per_s, 1),
            "clock": self.clock,
            "qp_fraction": round(self.qp_fraction, 4),
        }


def random_pairs(
    scene: Scene, robot: Robot, count: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``count`` free starts and free targets 0.5 .. 2.5 m away, as a planner's steering requests."""
    (x0, x1), (y0, y1) = scene.bounds
    starts, targets = [], []
    while len(starts) < count:
        p = rng.uniform([x0, y0], [x1, y1])
        ang = rng.uniform(-np.pi, np.pi)
        t = p + rng.uniform(0.5, 2.5) * np.array([np.cos(ang), np.sin(ang)])
        if not (scene.is_free(p[None])[0] and scene.is_free(t[None])[0]):
            continue
        q = np.zeros(robot.state_dim)
        g = np.zeros(robot.state_dim)
        q[:2], g[:2] = p, t
        if isinstance(robot, Unicycle):
            q[2], g[2] = rng.uniform(-np.pi, np.pi, size=2)
        elif isinstance(robot, DoubleIntegrator):
            q[2:] = rng.uniform(-0.3, 0.3, size=2)
            g[2:] = rng.uniform(-0.3, 0.3, size=2)
        starts.append(q)
        targets.append(g)
    return np.array(starts), np.array(targets)


def measure(
    scene: Scene,
    robot_name: str,
    steering: str,
    backend: str,
    N: int,
    pairs: tuple[np.ndarray, np.ndarray],
    max_steps: int,
    native: bool,
    clock: str = "wall",
) -> Measurement:
    """Steer all ``pairs`` in batches of ``N`` and time the ``steer`` calls."""
    robot = make_robot(robot_name)
    kwargs: dict[str, Any] = {"backend": backend, "max_steps": max_steps, "native": native}
    planner = STEERINGS[steering](robot, scene.barriers(), **kwargs)
    starts, targets = pairs
    # Warm up (backend workspaces, first-call overheads) on a short problem.
    planner.steer(starts[:1], targets[:1])
    steps = qps = calls = 0
    seconds = cpu = 0.0
    for lo in range(0, len(starts), N):
        s, t = starts[lo : lo + N], targets[lo : lo + N]
        t0, c0 = time.perf_counter(), time.process_time()
        res = planner.steer(s, t)
        seconds += time.perf_counter() - t0
        cpu += time.process_time() - c0
        steps += res.total_steps
        qps += int(res.qp_solves.sum())
        # One controller call per accepted step, plus the refused last one of
        # a trajectory that ended infeasible or unsafe; capped below by steps.
        calls += max(int(res.total_steps), int(res.qp_solves.sum()))
    path = "core" if planner.core is not None else "numpy"
    return Measurement(robot_name, steering, backend, N, path, steps, seconds, cpu, qps, calls, clock)


def table(rows: list[Measurement]) -> str:
    """A compact human-readable table: one line per (robot, steering, backend), one column per N."""
    sizes = sorted({(m.N, m.path) for m in rows}, key=lambda x: (x[0], x[1] != "core"))
    head = ["robot", "steering", "backend"] + [f"N={n}{'*' if p == 'core' else ''}" for n, p in sizes] + ["qp%"]
    lines = []
    keys: list[tuple[str, str, str]] = []
    for m in rows:
        k = (m.robot, m.steering, m.backend)
        if k not in keys:
            keys.append(k)
    for k in keys:
        cells = list(k)
        group = [m for m in rows if (m.robot, m.steering, m.backend) == k]
        for n, p in sizes:
            hit = [m for m in group if m.N == n and m.path == p]
            cells.append(f"{hit[0].steps_per_s:,.0f}" if hit else "-")
        total_calls = sum(m.controller_calls for m in group)
        cells.append(f"{100.0 * sum(m.qp_solves for m in group) / max(total_calls, 1):.0f}")
        lines.append(cells)
    widths = [max(len(str(r[i])) for r in [head, *lines]) for i in range(len(head))]
    fmt = lambda r: "  ".join(str(c).rjust(w) if i >= 3 else str(c).ljust(w) for i, (c, w) in enumerate(zip(r, widths)))  # noqa: E731
    out = [fmt(head), fmt(["-" * w for w in widths])] + [fmt(r) for r in lines]
    clock = rows[0].clock if rows else "wall"
    out.append(
        f"steps/s of safe integration ({clock} clock); N=n* is the native core (daqp only), N=n the numpy path; "
        "qp% = share of controller calls that needed the QP (closed-form box optimum or backend)."
    )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer pairs and shorter horizons")
    ap.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=ROBOTS)
    ap.add_argument("--steering", nargs="+", default=list(STEERINGS), choices=list(STEERINGS))
    ap.add_argument("--backends", nargs="+", default=None, help=f"default: {' '.join(default_backends())}")
    ap.add_argument("--sizes", nargs="+", type=int, default=list(SIZES))
    ap.add_argument("--scene", default="paper")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--clock",
        choices=("wall", "cpu"),
        default="wall",
        help="time base of steps_per_s: wall time (default) or process CPU time (for a shared, loaded machine)",
    )
    args = ap.parse_args(argv)
    backends = args.backends or default_backends()
    scene = load_scene(args.scene)
    rows: list[Measurement] = []
    for robot_name in args.robots:
        robot = make_robot(robot_name)
        for steering in args.steering:
            # Same pairs for every backend and N; at least the largest batch,
            # and enough one-at-a-time pairs for a stable rate.
            max_steps = (60 if args.quick else 300) if steering == "exact" else (60 if args.quick else 1000)
            count = max(max(args.sizes), 8 if args.quick else 64)
            pairs = random_pairs(scene, robot, count, np.random.default_rng(args.seed))
            for backend in backends:
                for N in args.sizes:
                    # One trajectory at a time needs fewer pairs to be stable.
                    sub = pairs if N > 1 else (pairs[0][: 8 if args.quick else 64], pairs[1][: 8 if args.quick else 64])
                    variants = [True, False] if backend == "daqp" else [False]
                    for native in variants:
                        m = measure(scene, robot_name, steering, backend, N, sub, max_steps, native, args.clock)
                        rows.append(m)
                        print(json.dumps(m.record()), flush=True)
    print(table(rows), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
