r"""Closed-form solutions of the two steering QPs over a rotated box.

The plain-float kernel (:mod:`cbf_ompl.scalar_kernel`) solves, at every step
whose unconstrained candidate breaks a row, one of

.. math::

    \min_u \|u - u_r\|^2
    \quad\text{or}\quad
    \min_{u, \delta} \|u - u_n\|^2 + w \delta^2
    \ \text{s.t.}\ L^\top u - \delta \le \beta,

subject to the barrier rows and the robot's own rows. For the robots of this
package the robot's rows are a box in a rotated frame
(:meth:`~cbf_ompl.robots.Robot.input_frame_s`): :math:`z = R u` with
:math:`R = [[c, s], [-s, c]]` and :math:`lo \le z \le hi`. A rotation keeps
:math:`\|u - u_r\|` the same, so over the box alone

* the CBF-QP is the projection of :math:`R u_r` onto the box (a clip per
  coordinate);
* the CLF-QP, with :math:`\delta = \max(0, L^\top u - \beta)` eliminated, is
  the minimum of the strictly convex
  :math:`F(z) = \|z - z_n\|^2 + w \max(0, \ell^\top z - \beta)^2`,
  :math:`\ell = R L`: its unconstrained minimiser if that lies in the box,
  else the best of the four edge minima (the minimiser of a convex function
  over a convex set lies on the boundary when the unconstrained one is
  outside), each a one-dimensional convex piecewise quadratic solved
  exactly.

If that box optimum also meets every barrier row it is the optimum of the
full QP (it solves a relaxation and is feasible), so the kernel takes it.
When it breaks exactly one barrier row :math:`\alpha^\top z \le b`, the
optimum over the box and that row lies on the line :math:`\alpha^\top z = b`
(were it strictly inside, it would be a local, hence the global, minimum
over the box alone, which breaks the row), so it is the minimum of a convex
function of one variable along the segment where the line crosses the box:
again closed form, again taken only if it meets every row. DAQP runs only
otherwise. The results are those of an exact QP solver up to
rounding; the tests compare them with DAQP.
"""

from __future__ import annotations

import math

__all__ = [
    "box_clf_minimum",
    "box_projection",
    "line_clf_minimum",
    "line_projection",
]

Frame = tuple[float, float, float, float, float, float]


def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


def box_projection(frame: Frame, u0: float, u1: float) -> tuple[float, float]:
    """The point of the box nearest to ``u`` (the CBF-QP over the box alone)."""
    c, s, lo0, hi0, lo1, hi1 = frame
    z0 = _clip(c * u0 + s * u1, lo0, hi0)
    z1 = _clip(-s * u0 + c * u1, lo1, hi1)
    return c * z0 - s * z1, s * z0 + c * z1


def _edge_minimum(fixed: float, zn_fixed: float, zn_free: float, l_fixed: float, l_free: float,
                  beta: float, w: float, lo: float, hi: float) -> tuple[float, float]:
    """Minimise F along an edge where one coordinate is ``fixed``; returns (free coordinate, F)."""
    offset = l_fixed * fixed - beta  # the penalty's argument is offset + l_free * t
    if offset + l_free * zn_free <= 0.0:
        t = zn_free  # the penalty-free piece's minimiser lies in its own region
    else:
        # Stationary point of the penalised piece, (t - zn) + w l (offset + l t) = 0.
        t = (zn_free - w * l_free * offset) / (1.0 + w * l_free * l_free)
        if offset + l_free * t < 0.0 and l_free != 0.0:
            t = -offset / l_free  # the kink between the two pieces
    t = _clip(t, lo, hi)
    pen = offset + l_free * t
    value = (fixed - zn_fixed) ** 2 + (t - zn_free) ** 2 + (w * pen * pen if pen > 0.0 else 0.0)
    return t, value


def box_clf_minimum(
    frame: Frame, un0: float, un1: float, L0: float, L1: float, beta: float, w: float
) -> tuple[float, float]:
    r"""Minimiser of :math:`\|u - u_n\|^2 + w \max(0, L^\top u - \beta)^2` over the box."""
    c, s, lo0, hi0, lo1, hi1 = frame
    zn0, zn1 = c * un0 + s * un1, -s * un0 + c * un1
    l0, l1 = c * L0 + s * L1, -s * L0 + c * L1
    excess = l0 * zn0 + l1 * zn1 - beta
    if excess > 0.0:
        k = w * excess / (1.0 + w * (l0 * l0 + l1 * l1))
        z0, z1 = zn0 - k * l0, zn1 - k * l1
    else:
        z0, z1 = zn0, zn1
    if not (lo0 <= z0 <= hi0 and lo1 <= z1 <= hi1):
        best = None
        for fixed in (lo0, hi0):
            t, val = _edge_minimum(fixed, zn0, zn1, l0, l1, beta, w, lo1, hi1)
            if best is None or val < best[0]:
                best = (val, fixed, t)
        for fixed in (lo1, hi1):
            t, val = _edge_minimum(fixed, zn1, zn0, l1, l0, beta, w, lo0, hi0)
            if val < best[0]:  # type: ignore[index]
                best = (val, t, fixed)
        assert best is not None
        _, z0, z1 = best
    return c * z0 - s * z1, s * z0 + c * z1


def _segment(frame: Frame, a0: float, a1: float, b: float) -> tuple[float, float, float, float, float, float] | None:
    """The line ``R a . z = b`` inside the box as ``p + t d``, ``t`` in ``[t_lo, t_hi]``; None if it misses the box.

    ``p`` is the line's point nearest the origin of ``z`` and ``d`` its direction.
    """
    c, s, lo0, hi0, lo1, hi1 = frame
    al0, al1 = c * a0 + s * a1, -s * a0 + c * a1
    n2 = al0 * al0 + al1 * al1
    if not n2 > 0.0:
        return None
    p0, p1 = al0 * b / n2, al1 * b / n2
    d0, d1 = -al1, al0
    # A direction component at rounding level means the line is parallel to
    # that side pair (the unicycle's rows are parallel to its heading axis,
    # and the rotation leaves ~1e-18 behind); treating it as a slope would
    # cut the segment at an arbitrary point.
    tiny = 1e-12 * math.sqrt(n2)
    t_lo, t_hi = -math.inf, math.inf
    for p, d, lo, hi in ((p0, d0, lo0, hi0), (p1, d1, lo1, hi1)):
        if abs(d) > tiny:
            ta, tb = (lo - p) / d, (hi - p) / d
            t_lo, t_hi = max(t_lo, min(ta, tb)), min(t_hi, max(ta, tb))
        elif not lo - 1e-12 * (1.0 + abs(lo)) <= p <= hi + 1e-12 * (1.0 + abs(hi)):
            return None
    if t_lo > t_hi:
        return None
    return p0, p1, d0, d1, t_lo, t_hi


def _on_segment(frame: Frame, seg: tuple[float, ...], t: float) -> tuple[float, float]:
    c, s, lo0, hi0, lo1, hi1 = frame
    p0, p1, d0, d1, t_lo, t_hi = seg
    t = _clip(t, t_lo, t_hi)
    # Clamped into the box, which rounding may have left by an ulp.
    z0 = _clip(p0 + t * d0, lo0, hi0)
    z1 = _clip(p1 + t * d1, lo1, hi1)
    return c * z0 - s * z1, s * z0 + c * z1


def line_projection(
    frame: Frame, u0: float, u1: float, a0: float, a1: float, b: float
) -> tuple[float, float] | None:
    """The CBF-QP over the box and the one row ``a . u <= b`` that the box optimum breaks; None if the row misses the box."""
    seg = _segment(frame, a0, a1, b)
    if seg is None:
        return None
    c, s = frame[0], frame[1]
    zr0, zr1 = c * u0 + s * u1, -s * u0 + c * u1
    p0, p1, d0, d1, _, _ = seg
    # The nearest point of the line to z_ref, then clipped along the segment.
    t = ((zr0 - p0) * d0 + (zr1 - p1) * d1) / (d0 * d0 + d1 * d1)
    return _on_segment(frame, seg, t)


def line_clf_minimum(
    frame: Frame,
    un0: float,
    un1: float,
    L0: float,
    L1: float,
    beta: float,
    w: float,
    a0: float,
    a1: float,
    b: float,
) -> tuple[float, float] | None:
    r"""The CLF-QP over the box and the one row ``a . u <= b`` that the box optimum breaks; None if the row misses the box.

    Along the line :math:`z = p + t d` the objective is
    :math:`|p + t d - z_n|^2 + w \max(0, \ell^\top p - \beta + t\, \ell^\top d)^2`,
    a convex piecewise quadratic in :math:`t`, minimised as in the edge case.
    """
    seg = _segment(frame, a0, a1, b)
    if seg is None:
        return None
    c, s = frame[0], frame[1]
    zn0, zn1 = c * un0 + s * un1, -s * un0 + c * un1
    l0, l1 = c * L0 + s * L1, -s * L0 + c * L1
    p0, p1, d0, d1, _, _ = seg
    dd = d0 * d0 + d1 * d1
    t_free = ((zn0 - p0) * d0 + (zn1 - p1) * d1) / dd  # minimiser without the penalty
    offset = l0 * p0 + l1 * p1 - beta
    ld = l0 * d0 + l1 * d1
    if offset + ld * t_free <= 0.0:
        t = t_free
    else:
        # Stationary point of dd (t - t_free)^2 + w (offset + ld t)^2.
        t = (dd * t_free - w * ld * offset) / (dd + w * ld * ld)
        if offset + ld * t < 0.0 and ld != 0.0:
            t = -offset / ld  # the kink between the two pieces
    return _on_segment(frame, seg, t)
