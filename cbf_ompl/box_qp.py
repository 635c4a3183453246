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
full QP (it solves a relaxation and is feasible), so the kernel takes it and
calls DAQP only otherwise. The results are those of an exact QP solver up to
rounding; the tests compare them with DAQP.
"""

from __future__ import annotations

__all__ = [
    "box_clf_minimum",
    "box_projection",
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
