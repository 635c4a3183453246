"""What each shape's inflation adds beyond the exact set, one JSON line per case (issue 23, the contain rule).

For a bare shape S and the robot radius r, the exact set is the parallel
body M = {p : S.distance(p) <= r} (the reference points whose robot disc or
ball touches S); the barrier's unsafe set is U = {p : h(p) <= 0}. The
contain rule is M subset U. Measured per case, by Monte Carlo over a box
around U (``--samples`` uniform points, a fixed seed):

- ``excess``: the area (2-D) or volume (3-D) of U \\ M, and its share of M's;
- ``largest_distance``: max over sampled points of U of ``distance - r``,
  how far beyond the robot's true reach U takes free space;
- ``missed``: the area or volume of M \\ U (0 for a sound inflation; the
  paper's ellipses miss some), and the points of M outside U.

Every registered shape is measured on the cases its module lists in
``INFLATION_CASES`` (a list of ``(label, shape, robot_radius, inflation)``)
when it has them, else on the ellipse family's built-in cases below.

Usage::

    python benchmarks/shape_inflation.py [--samples 400000] [--seed 1]
"""

from __future__ import annotations

import argparse
import importlib
import json
from collections.abc import Iterable
from typing import Any

import numpy as np

from cbf_ompl.geometry.shapes import Shape, shapes
from cbf_ompl.geometry.shapes.ellipse import Ellipse


def ellipse_cases() -> list[tuple[str, Shape, float, str]]:
    """The paper scene's elongated ellipse and its 3-D counterparts."""
    out: list[tuple[str, Shape, float, str]] = []
    for mode in ("contain", "paper"):
        out += [
            ("circle 1.5, r 0.4", Ellipse.circle((0.0, 0.0), 1.5), 0.4, mode),
            ("ellipse (1.8, 0.4), r 0.4", Ellipse.ellipse((0.0, 0.0), (1.8, 0.4), 60.0), 0.4, mode),
            ("sphere 1.0, r 0.3", Ellipse.sphere((0.0, 0.0, 0.0), 1.0), 0.3, mode),
            ("ellipsoid (1.8, 0.4, 1.0), r 0.4",
             Ellipse.ellipsoid((0.0, 0.0, 0.0), (1.8, 0.4, 1.0), (10.0, 20.0, 30.0)), 0.4, mode),
            ("ellipsoid (2.0, 0.2, 0.2), r 0.25",
             Ellipse.ellipsoid((0.0, 0.0, 0.0), (2.0, 0.2, 0.2)), 0.25, mode),
        ]
    return out


def all_cases() -> Iterable[tuple[str, Shape, float, str]]:
    for cls in shapes():
        module = importlib.import_module(cls.__module__)
        cases = getattr(module, "INFLATION_CASES", None)
        if cases is None and cls is Ellipse:
            cases = ellipse_cases()
        yield from cases or []


def measure(shape: Shape, r: float, inflation: str, samples: int, rng: np.random.Generator) -> dict[str, Any]:
    bar = shape.barrier([shape], r, inflation)
    dim = shape.dim
    center = np.asarray(shape.center, dtype=float)
    # A box that holds U and M (both star-shaped about the centre): the
    # farthest boundary crossing along many rays, found by doubling and bisection, plus 10%.
    u = rng.normal(size=(4000, dim))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    extent = 0.0
    for member in (lambda q: bar.compute_barrier(q)[:, 0] <= 0.0, lambda q: shape.distance(q) <= r):
        t = np.full(len(u), 1e-3)
        for _ in range(80):
            grow = member(center + t[:, None] * u)
            if not grow.any():
                break
            t = np.where(grow, 2.0 * t, t)
        lo, hi = 0.5 * t, t  # then bisect: the crossing is in (t / 2, t]
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            inside = member(center + mid[:, None] * u)
            lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
        extent = max(extent, float(hi.max()))
    extent *= 1.1
    pts = center + rng.uniform(-extent, extent, (samples, dim))
    in_u = bar.compute_barrier(pts)[:, 0] <= 0.0
    d = shape.distance(pts)
    in_m = d <= r
    cell = (2.0 * extent) ** dim / samples
    m_size = float(in_m.sum() * cell)
    excess = float((in_u & ~in_m).sum() * cell)
    missed = float((in_m & ~in_u).sum() * cell)
    largest = float((d[in_u] - r).max()) if in_u.any() else 0.0
    return {
        "dim": dim,
        "exact_size": round(m_size, 5),
        "excess": round(excess, 5),
        "excess_share": round(excess / m_size, 5) if m_size else None,
        "largest_distance": round(max(largest, 0.0), 5),
        "missed": round(missed, 5),
        "missed_points": int((in_m & ~in_u).sum()),
        "samples": samples,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=400_000)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    for label, shape, r, inflation in all_cases():
        row = {"case": label, "kind": shape.kind, "robot_radius": r, "inflation": inflation}
        row.update(measure(shape, r, inflation, args.samples, rng))
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
