r"""Inflating an elliptic obstacle by the robot radius, so the reference point may be treated as a point.

The paper (Eq. 10) inflates each semi-axis by the robot radius,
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
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "INFLATIONS",
    "inflated_semi_axes",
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
