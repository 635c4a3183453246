"""What each shape family's barrier adds beyond the exact unsafe set, by Monte Carlo.

The exact unsafe set of a shape ``S`` for a robot of radius ``r`` is the
shape grown by ``r``, ``{p : S.distance(p) <= r}`` (every reference point
whose robot disc/ball touches ``S``). A barrier's unsafe set ``{h <= 0}``
must contain it (the contain rule); this script measures, per family, how
much more it takes:

- ``excess``: the area (2-D) or volume (3-D) of ``{h <= 0}`` minus the exact
  set, ``vol(box) * #(h <= 0 and d > r) / N`` over ``N`` uniform samples of a
  bounding box around the grown shape, with its standard error;
- ``max_gap``: the largest ``d(p) - r`` over the sampled points with
  ``h(p) <= 0`` (how far beyond the exact set the barrier reaches; a lower
  estimate of the supremum, the samples' resolution below it);
- ``violations``: sampled points with ``d <= r`` but ``h > 0`` (must be 0).

Families: the 2-D ellipse and the 3-D ellipsoid with ``inflation =
"contain"`` (the proved families of ``shapes/_ellipse_geometry.py``), the
circle and the sphere (exact), and the distance barriers of the 2-D box, the
3-D box and the cylinder (exact by construction: ``h = d - r``).

Usage::

    python benchmarks/shape_inflation.py                # 400,000 samples per row
    python benchmarks/shape_inflation.py --samples 2000000 --seed 7
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Iterator

import numpy as np

from cbf_ompl.geometry.shapes.base import Shape
from cbf_ompl.geometry.shapes.box import Box
from cbf_ompl.geometry.shapes.cylinder import Cylinder
from cbf_ompl.geometry.shapes.ellipse import Ellipse

_CHUNK = 100_000


def cases() -> Iterator[tuple[str, Shape, float]]:
    """(label, shape, robot radius) rows of the table."""
    yield "ellipse (paper's 1.8 x 0.4, 30 deg)", Ellipse.ellipse((0.0, 0.0), (1.8, 0.4), 30.0), 0.4
    yield "ellipse (1.0 x 0.5)", Ellipse.ellipse((0.0, 0.0), (1.0, 0.5), 0.0), 0.3
    yield "ellipse (2.0 x 0.1)", Ellipse.ellipse((0.0, 0.0), (2.0, 0.1), 0.0), 0.3
    yield "circle (r 1.0)", Ellipse.circle((0.0, 0.0), 1.0), 0.4
    yield "ellipsoid (1.8 x 0.8 x 0.4, rpy 10/20/30)", Ellipse.ellipsoid((0.0, 0.0, 0.0), (1.8, 0.8, 0.4), (10, 20, 30)), 0.4
    yield "ellipsoid (1.0 x 1.0 x 0.3)", Ellipse.ellipsoid((0.0, 0.0, 0.0), (1.0, 1.0, 0.3)), 0.3
    yield "sphere (r 1.0)", Ellipse.sphere((0.0, 0.0, 0.0), 1.0), 0.4
    yield "box 2-D (2.0 x 0.5, 30 deg)", Box((0.0, 0.0), (2.0, 0.5), angle_deg=30.0), 0.4
    yield "box 3-D (2.0 x 1.0 x 0.5, rpy 10/20/30)", Box((0.0, 0.0, 0.0), (2.0, 1.0, 0.5), rpy_deg=(10, 20, 30)), 0.4
    yield "cylinder (r 0.5, length 2.0, rpy 30/40/0)", Cylinder((0.0, 0.0, 0.0), 0.5, 2.0, (30, 40, 0)), 0.4


def measure(shape: Shape, r: float, samples: int, rng: np.random.Generator) -> dict[str, float]:
    """Monte Carlo over a cube around the shape grown by r plus the barrier's reach."""
    dim = shape.dim
    bar = type(shape).barrier([shape], r, "contain", dim=dim)
    # Half-width: the shape's extent (its largest distance from the centre is
    # below the sum of its sizes) grown by 2 r and a margin, so {h <= 0} fits.
    entry = shape.to_entry()
    extent = sum(abs(float(v)) for key in ("size", "semi_axes") for v in entry.get(key, []))
    extent += float(entry.get("radius", 0.0)) + float(entry.get("length", 0.0))
    half = extent + 2.0 * r + 0.5
    centre = np.asarray(shape.center)
    unsafe = exact = extra = bad = 0
    gap = 0.0
    for start in range(0, samples, _CHUNK):
        n = min(_CHUNK, samples - start)
        pts = centre + rng.uniform(-half, half, (n, dim))
        d = shape.distance(pts)
        h = bar.compute_barrier(pts)[:, 0]
        in_h = h <= 0.0
        in_exact = d <= r
        unsafe += int(in_h.sum())
        exact += int(in_exact.sum())
        beyond = in_h & ~in_exact
        extra += int(beyond.sum())
        bad += int((in_exact & ~in_h).sum())
        if beyond.any():
            gap = max(gap, float((d[beyond] - r).max()))
    vol = (2.0 * half) ** dim
    frac = extra / samples
    return {
        "exact": vol * exact / samples,
        "barrier": vol * unsafe / samples,
        "excess": vol * frac,
        "excess_se": vol * math.sqrt(frac * (1.0 - frac) / samples),
        "excess_pct": 100.0 * extra / max(exact, 1),
        "max_gap": gap,
        "violations": bad,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--samples", type=int, default=400_000, help="Monte Carlo samples per row")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    head = f"{'shape':46s} {'r':>4s} {'exact':>9s} {'barrier':>9s} {'excess':>18s} {'excess %':>8s} {'max gap':>8s} {'viol':>4s}"
    print(f"# {args.samples} samples per row, seed {args.seed}; areas (2-D) in m^2, volumes (3-D) in m^3")
    print(head)
    t0 = time.perf_counter()
    for label, shape, r in cases():
        m = measure(shape, r, args.samples, rng)
        excess = f"{m['excess']:.4f} +- {m['excess_se']:.4f}"
        print(f"{label:46s} {r:4.2f} {m['exact']:9.4f} {m['barrier']:9.4f} {excess:>18s} {m['excess_pct']:8.2f}"
              f" {m['max_gap']:8.4f} {m['violations']:4d}")
    print(f"# {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
