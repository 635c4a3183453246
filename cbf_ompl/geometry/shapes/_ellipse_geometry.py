r"""The ellipse family's geometry: inflation by the robot radius and the exact distance to the bare shape.

**2-D inflation** (kept exactly as it was). The paper (Eq. 10) inflates each
semi-axis by the robot radius,
:math:`\tilde a = a + r`, :math:`\tilde b = b + r`. For a circle that is the
Minkowski sum of the obstacle and the robot disc, exactly. For an ellipse
with :math:`a \ne b` it is not: the set of reference points whose robot disc
touches the obstacle (the parallel body at distance :math:`r`) sticks out of
the :math:`(a + r, b + r)` ellipse between the axes, by up to 6.5 cm for the
``paper`` scene's :math:`(1.8, 0.4)` ellipse and :math:`r = 0.4`. A point
outside that ellipse may still have its robot disc overlap the obstacle.

``inflation = "contain"`` (the default) uses the smallest ellipse, with the
same centre and axes, that we can *prove* contains the parallel body. With
:math:`a \ge b > 0` and support functions (an ellipse's is
:math:`h(u) = \sqrt{A^2 u_1^2 + B^2 u_2^2}`; the parallel body's is
:math:`h_E(u) + r`; one convex set contains another iff its support function
is at least as large in every direction), containment of the parallel body
in the :math:`(A, B)` ellipse reads, with :math:`t = u_1^2 \in [0, 1]`,

.. math::

    A^2 t + B^2 (1 - t) \ge \left(\sqrt{a^2 t + b^2 (1 - t)} + r\right)^2 .

Two families of sound :math:`(A, B)` follow from bounding the square root:

1. :math:`B = b + r` and :math:`A^2 = a^2 + r^2 + r b + r a^2 / b`: with
   :math:`B = b + r` the condition is tight at :math:`t \to 0`, and by
   concavity of the square root this :math:`A` is the smallest that works.
2. For any :math:`\beta > 0`: :math:`B^2 = (b + r)^2 + \beta` and
   :math:`A^2 = a^2 + 2 b r + r^2 + \beta + r^2 (a^2 - b^2) / \beta`
   (from :math:`\sqrt{b^2 + c^2 t} \le b + c \sqrt t`, :math:`c^2 = a^2 - b^2`,
   and a non-positive discriminant). This family also covers :math:`b = 0`.

Each candidate is a proof on its own, so the choice among them only affects
how tight the inflation is: we take the candidate (family 1, and family 2
over a fixed grid of :math:`\beta`) whose largest overshoot
:math:`\max(A - (a + r), B - (b + r))` is smallest. The parallel body
reaches exactly :math:`a + r` and :math:`b + r` along the axes, so that is
how much free space the inflation can take beyond the robot's true reach
there; e.g. :math:`(1.8, 0.4)`, :math:`r = 0.4` gives about
:math:`(2.36, 0.96)` against the paper's :math:`(2.2, 0.8)`. Circles
(:math:`a = b`) get :math:`a + r` exactly in both modes.

``inflation = "paper"`` keeps Eq. 10, for comparisons with the paper.

**3-D inflation, "contain".** For an ellipsoid with semi-axes
:math:`a_1, a_2, a_3 \ge 0` (in its own frame) and the robot ball of radius
:math:`r`, the support function of the ellipsoid is
:math:`h(u) = \sqrt{S(u)}`, :math:`S(u) = \sum_i a_i^2 u_i^2`, and that of the
parallel body (every point within :math:`r`) is :math:`\sqrt{S} + r`. The
ellipsoid with semi-axes :math:`A_i` (same centre and axes) contains the
parallel body iff, for every unit :math:`u`,

.. math:: \sum_i A_i^2 u_i^2 \ge S + 2 r \sqrt{S} + r^2 .

For any :math:`k > 0`, :math:`2\sqrt{S} \le S / k + k` (AM-GM,
:math:`(\sqrt S - k)^2 \ge 0`), so the right side is at most
:math:`S (1 + r/k) + r k + r^2 = \sum_i u_i^2 \left(a_i^2 (1 + r/k) + r^2 + r k\right)`
(using :math:`\sum_i u_i^2 = 1`). Hence

.. math:: A_i^2 = a_i^2 \left(1 + \frac{r}{k}\right) + r^2 + r k

contains the parallel body, for every :math:`k > 0`: each :math:`k` is a proof
on its own. It is tight along axis :math:`i` when :math:`k = a_i`
(:math:`A_i = a_i + r`), so a sphere (:math:`k = a`) gets :math:`a + r`
exactly. We take the :math:`k` of a geometric grid over
:math:`[a_{\min}, a_{\max}]` whose largest overshoot
:math:`\max_i (A_i - a_i - r)` is smallest. ``"paper"`` is
:math:`a_i + r` in 3-D as in 2-D.

**Distance.** In the shape's frame, a point :math:`y` outside the bare
ellipse/ellipsoid has its closest point :math:`x_i = a_i^2 y_i / (a_i^2 + t)`
for the unique root :math:`t > 0` of
:math:`F(t) = \sum_i (a_i y_i / (a_i^2 + t))^2 - 1` (Lagrange multiplier;
Eberly, "Distance from a point to an ellipse, an ellipsoid, or a
hyperellipsoid"). :math:`F` decreases on :math:`t \ge 0`, :math:`F(0) > 0`
outside and :math:`F(\|a \circ y\|) \le 0`, so bisection on
:math:`[0, \|a \circ y\|]` converges to the root (to the last bit).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "INFLATIONS",
    "ellipse_distance_local",
    "inflated_semi_axes",
    "inflated_semi_axes_3d",
]

#: The inflation modes a scene may name (its ``inflation`` key).
INFLATIONS = ("contain", "paper")

# beta / (r c) of family 2 tried: a geometric grid wide enough that the best
# one is within a fraction of a percent of the family's optimum.
_BETA_FACTORS = np.geomspace(1e-3, 1e3, 121)


def _contain(a: float, b: float, r: float) -> tuple[float, float]:
    """(A, B) for the major semi-axis ``a`` >= minor ``b`` >= 0, along the same axes."""
    if r == 0.0 or a == b:
        return a + r, b + r
    candidates: list[tuple[float, float]] = []
    if b > 0.0:
        candidates.append((math.sqrt(a * a + r * r + r * b + r * a * a / b), b + r))
    c2 = a * a - b * b
    for beta in _BETA_FACTORS * (r * math.sqrt(c2)):
        big = math.sqrt(a * a + 2.0 * b * r + r * r + beta + r * r * c2 / beta)
        small = math.sqrt((b + r) * (b + r) + beta)
        candidates.append((big, small))
    return min(candidates, key=lambda ab: max(ab[0] - (a + r), ab[1] - (b + r)))


def inflated_semi_axes(semi_axes: ArrayLike, robot_radius: float, inflation: str = "contain") -> NDArray[np.float64]:
    """The inflated semi-axes of ``(N, 2)`` obstacle semi-axes (each row ``(a, b)``, ``a`` along the angle).

    Parameters
    ----------
    semi_axes
        Semi-axes before inflation, non-negative.
    robot_radius
        :math:`r \\ge 0`.
    inflation
        ``"contain"`` (an ellipse that provably contains every reference
        point whose robot disc touches the obstacle) or ``"paper"``
        (:math:`(a + r, b + r)`, the paper's Eq. 10).

    Returns
    -------
    ndarray
        ``(N, 2)`` inflated semi-axes in the same order as the input.

    Raises
    ------
    ValueError
        For an unknown ``inflation`` (the scene checks it first, with a
        :class:`~cbf_ompl.exceptions.SceneError`).
    """
    semi = np.asarray(semi_axes, dtype=float).reshape(-1, 2)
    r = float(robot_radius)
    if inflation == "paper":
        return semi + r
    if inflation != "contain":
        raise ValueError(f"inflation must be one of {list(INFLATIONS)}, got {inflation!r}")
    out = np.empty_like(semi)
    for i, (a, b) in enumerate(semi):
        if a >= b:
            out[i] = _contain(float(a), float(b), r)
        else:
            big, small = _contain(float(b), float(a), r)
            out[i] = small, big
    return out


# k / a_max of the 3-D family tried, beyond [a_min, a_max] when the axes are close.
_K_POINTS = 241


def _contain_3d(a: NDArray[np.float64], r: float) -> NDArray[np.float64]:
    """Semi-axes A of the 3-D family (module docstring) for bare semi-axes ``a`` (3,)."""
    if r == 0.0 or a.min() == a.max():
        return a + r
    top = float(a.max())
    low = max(float(a.min()), 1e-3 * top)
    ks = np.geomspace(low, top, _K_POINTS)
    A = np.sqrt(a[None, :] ** 2 * (1.0 + r / ks[:, None]) + r * r + r * ks[:, None])  # (K, 3)
    best = int(np.argmin((A - (a[None, :] + r)).max(axis=1)))
    return A[best]


def inflated_semi_axes_3d(semi_axes: ArrayLike, robot_radius: float, inflation: str = "contain") -> NDArray[np.float64]:
    """The inflated semi-axes of ``(N, 3)`` ellipsoid semi-axes (module docstring, "3-D inflation").

    Raises
    ------
    ValueError
        For an unknown ``inflation``.
    """
    semi = np.asarray(semi_axes, dtype=float).reshape(-1, 3)
    r = float(robot_radius)
    if inflation == "paper":
        return semi + r
    if inflation != "contain":
        raise ValueError(f"inflation must be one of {list(INFLATIONS)}, got {inflation!r}")
    out = np.empty_like(semi)
    for i, a in enumerate(semi):
        out[i] = _contain_3d(a, r)
    return out


# Bisection steps: the bracket [0, |a y|] halves each time; 160 reach the
# last bit of any double root (the loop also stops once nothing changes).
_BISECTIONS = 160


def ellipse_distance_local(y: ArrayLike, semi_axes: ArrayLike) -> NDArray[np.float64]:
    """Exact distance from points ``y`` ``(N, D)``, in the shape's own frame, to the bare ellipse(oid), ``(N,)``.

    ``semi_axes`` ``(D,)`` are non-negative (a zero one is a flat shape);
    points inside (or on) the shape have distance 0.
    """
    pts = np.asarray(y, dtype=float)
    a = np.asarray(semi_axes, dtype=float)
    flat = a * a == 0.0  # a zero (or squared-to-zero) semi-axis: a flat shape
    with np.errstate(divide="ignore", invalid="ignore"):
        level = np.where(flat[None, :], np.where(pts == 0.0, 0.0, np.inf), (pts / np.where(flat, 1.0, a)) ** 2)
    inside = level.sum(axis=1) <= 1.0
    out = np.zeros(len(pts))
    todo = np.flatnonzero(~inside & np.isfinite(pts).all(axis=1))
    out[~np.isfinite(pts).all(axis=1)] = np.nan
    if not todo.size:
        return out
    p = np.abs(pts[todo])  # the closest point is in the same orthant: work in the first one
    a2 = a * a
    ay = a[None, :] * p
    lo = np.zeros(len(p))
    hi = np.sqrt((ay * ay).sum(axis=1))
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.nansum((ay / (a2[None, :] + mid[:, None])) ** 2, axis=1) - 1.0
        pos = f > 0.0
        lo, hi = np.where(pos, mid, lo), np.where(pos, hi, mid)
        # 4 ulps of the root: the closest point, and so the distance, to rounding.
        if np.all(hi - lo <= 8.9e-16 * hi):
            break
    t = 0.5 * (lo + hi)
    den = a2[None, :] + t[:, None]
    # 0 / 0 only on a flat axis at t = 0 (a point shape): the closest point has 0 there.
    x = np.divide(a2[None, :] * p, den, out=np.zeros_like(p), where=den > 0.0)
    out[todo] = np.sqrt(((p - x) ** 2).sum(axis=1))
    return out
