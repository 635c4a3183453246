r"""Informed sampling for the path-length objective: the reference loop's copy of ``plan/informed.hpp``.

Once a solution of cost :math:`c` exists, a reference point :math:`x` can
lie on a cheaper path only if

.. math:: \|x - a\| + \|x - g\| \le c + r,

with :math:`a` the root's reference point, :math:`g` the goal centre and
:math:`r` the radius the iterations test. Proof: a path through :math:`x`
ending at a goal state with reference point :math:`e` (:math:`\|e - g\| \le
r`) costs at least :math:`\|x - a\| + \|x - e\|` (an arc is no shorter than
its chord) :math:`\ge \|x - a\| + \|x - g\| - r` (triangle inequality). So
the prolate hyperspheroid with foci :math:`a, g` and transverse diameter
:math:`c + r` is admissible in 2-D and 3-D; :math:`c - r` would not be (a
path ending on the near side of the goal ball would be cut off).

The draw is uniform on the hyperspheroid within the sample box, by rejection
in whichever direction wastes fewer draws (the smaller of the two sets is
drawn from), :data:`INFORMED_TRIES` draws at most. The core's draw
(``plan/informed.hpp``) uses its own generator; this one uses the reference
loop's numpy generator, so the two loops agree in law, not draw for draw.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..native import _core
from .reference_point import sample_ball

__all__ = [
    "INFORMED_TRIES",
    "informed_point",
    "informed_transverse",
    "prolate_contains",
]

FloatArray = NDArray[np.float64]

#: Rejected draws before the informed draw gives up (the core's value).
INFORMED_TRIES: int = _core.INFORMED_TRIES


def informed_transverse(best_cost: float, goal_radius: float) -> float:
    """The admissible transverse diameter :math:`c + r` (see the module docstring)."""
    return best_cost + goal_radius


def prolate_contains(x: ArrayLike, a: ArrayLike, b: ArrayLike, transverse: float) -> NDArray[np.bool_]:
    """Whether each point of ``x`` (``(N, D)`` or ``(D,)``) has :math:`\\|x-a\\| + \\|x-b\\| \\le` ``transverse``."""
    pts = np.atleast_2d(np.asarray(x, dtype=float))
    da = np.linalg.norm(pts - np.asarray(a, dtype=float), axis=1)
    db = np.linalg.norm(pts - np.asarray(b, dtype=float), axis=1)
    return np.asarray(da + db <= transverse)


def _frame(u: FloatArray) -> FloatArray:
    """An orthonormal frame (rows) whose first row is the unit vector ``u``."""
    d = len(u)
    m = np.eye(d)
    k = int(np.argmin(np.abs(u)))
    rest = [m[k]] + [m[i] for i in range(d) if i != k]
    rows = [u]
    for e in rest:
        v = e - sum(float(e @ r) * r for r in rows)
        n = float(np.linalg.norm(v))
        if n > 1e-9 and len(rows) < d:
            rows.append(v / n)
    return np.array(rows)


def informed_point(
    rng: np.random.Generator, a: ArrayLike, b: ArrayLike, transverse: float, low: ArrayLike, high: ArrayLike
) -> FloatArray | None:
    """A point uniform on the hyperspheroid (foci ``a``, ``b``) within the box ``[low, high)``; None after the tries."""
    fa, fb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    lo, hi = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    d = len(fa)
    dist = float(np.linalg.norm(fb - fa))
    c = max(transverse, dist)
    conj = math.sqrt(max(0.0, c * c - dist * dist))
    u = (fb - fa) / dist if dist > 0.0 else np.eye(d)[0]
    frame = _frame(u)
    axes = np.array([0.5 * c] + [0.5 * conj] * (d - 1))
    unit = math.pi if d == 2 else 4.0 / 3.0 * math.pi
    from_set = unit * float(np.prod(axes)) < float(np.prod(np.maximum(hi - lo, 0.0)))
    centre = 0.5 * (fa + fb)
    for _ in range(INFORMED_TRIES):
        if from_set:
            x = centre + (axes * sample_ball(rng, np.zeros(d), 1.0)) @ frame
            if np.all((x >= lo) & (x < hi)):
                return x
        else:
            x = rng.uniform(lo, hi)
            if bool(prolate_contains(x, fa, fb, c)[0]):
                return x
    return None
