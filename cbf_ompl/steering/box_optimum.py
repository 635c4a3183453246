r"""Closed-form optima of the CBF-QP over a robot's input box (the numpy twin of the core's ``box_qp.hpp``).

For a robot whose own rows form a box in a rotated frame
(:meth:`~cbf_ompl.robots.Robot.input_frame`), two relaxations of the CBF-QP
have closed forms: the robot's rows alone (a clip, as in the native core),
and those plus the one barrier row that clip breaks. A candidate that meets
every row is the QP's exact optimum (it is optimal for a relaxation and
feasible for the original); :class:`~cbf_ompl.steering.CbfQpFilter` tries
them before it calls the QP backend.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..robots.base import FloatArray, InputFrame

__all__ = [
    "CLOSED_FORM_TOL",
    "box_optimum",
]

# Relative slack with which a closed-form candidate must meet the rows: far
# above the rounding of its few operations, far below any real violation, so
# an accepted candidate is the QP's exact optimum up to rounding (a backend's
# answer is only held to its feasibility_tol, 1e-7 by default).
CLOSED_FORM_TOL = 1e-12


def _frame_rows(frame: InputFrame, idx: NDArray[np.int64]) -> InputFrame:
    """The frame of the problems ``idx`` (float entries are shared by all)."""
    return tuple(v[idx] if isinstance(v, np.ndarray) else v for v in frame)  # type: ignore[return-value]


def _line_interval(
    p: FloatArray, d: FloatArray, lo: FloatArray | float, hi: FloatArray | float, tiny: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The ``t`` with ``lo <= p + t d <= hi``, as ``[t_lo, t_hi]`` (empty where ``t_lo > t_hi``).

    ``|d| <= tiny`` counts as parallel to the side pair: a rounding-level
    slope (the unicycle's rows are parallel to its heading axis, and the
    rotation leaves ~1e-18 behind) would otherwise cut the line at an
    arbitrary point (see ``segment`` in ``cbf_ompl/native/src/qp/box_qp.hpp``).
    """
    moving = np.abs(d) > tiny
    inv = np.divide(1.0, d, out=np.zeros_like(d), where=moving)
    ta, tb = (lo - p) * inv, (hi - p) * inv
    t_lo, t_hi = np.minimum(ta, tb), np.maximum(ta, tb)
    if not moving.all():
        # Parallel to this side pair: no bound on t if p lies between them, else nothing fits.
        inside = (p >= lo) & (p <= hi)
        still = ~moving
        t_lo[still] = np.where(inside, -np.inf, np.inf)[still]
        t_hi[still] = np.where(inside, np.inf, -np.inf)[still]
    return t_lo, t_hi


def box_optimum(
    frame: InputFrame, u: FloatArray, a0: FloatArray, a1: FloatArray, b: FloatArray, thr: FloatArray
) -> tuple[NDArray[np.bool_], FloatArray]:
    r"""The CBF-QP optimum, in closed form, of the problems where at most one barrier row binds.

    In the frame :math:`z = R u` (:meth:`~cbf_ompl.robots.Robot.input_frame`)
    the robot's rows are the box :math:`lo \le z \le hi`, the cost
    :math:`\|u - u_{ref}\|^2` is :math:`\|z - z_{ref}\|^2`, and barrier row
    :math:`a^\top u \le b` reads :math:`\alpha^\top z \le b`, :math:`\alpha = R a`.
    Both candidates below minimise the cost over a relaxation (a subset of
    the rows), so where one meets every row it is the QP's optimum:

    * the box optimum, :math:`z_{ref}` clipped to the box (the same
      expressions as the native core's ``boxqp::projection``);
    * where that breaks exactly one barrier row, the optimum over the box and
      that row alone. The row is active there (the box optimum breaks it),
      so it is the point of the segment :math:`\{\alpha^\top z = b\} \cap`
      box nearest to :math:`z_{ref}`: the projection onto the line, moved
      along it into the box.

    "Meets" is up to ``thr`` (``b`` widened by a relative
    ``CLOSED_FORM_TOL`` for rounding); a candidate lies in the box by
    construction. Returns which problems are settled and, for every
    problem, a candidate ``u`` (meaningless where not settled).
    """
    c, s, lo0, hi0, lo1, hi1 = frame
    u0, u1 = u[:, 0], u[:, 1]
    zr0 = c * u0 + s * u1
    zr1 = -s * u0 + c * u1
    z0 = np.minimum(np.maximum(zr0, lo0), hi0)
    z1 = np.minimum(np.maximum(zr1, lo1), hi1)
    out = np.empty_like(u)
    out[:, 0] = c * z0 - s * z1
    out[:, 1] = s * z0 + c * z1
    broken = a0 * out[:, 0:1] + a1 * out[:, 1:2] > thr
    n_broken = np.count_nonzero(broken, axis=1)
    settled = n_broken == 0
    line = np.flatnonzero(n_broken == 1)
    if not len(line):
        return settled, out
    j = broken[line].argmax(axis=1)
    A0, A1, B = a0[line, j], a1[line, j], b[line, j]
    c, s, lo0, hi0, lo1, hi1 = _frame_rows(frame, line)
    al0 = c * A0 + s * A1
    al1 = -s * A0 + c * A1
    r0, r1 = zr0[line], zr1[line]
    norm2 = al0 * al0 + al1 * al1
    nonzero = norm2 > 0.0
    excess = np.divide(al0 * r0 + al1 * r1 - B, norm2, out=np.zeros_like(norm2), where=nonzero)
    p0, p1 = r0 - excess * al0, r1 - excess * al1
    # Along the line z = p + t (-al1, al0); t = 0 is the projection itself.
    tiny = 1e-12 * np.sqrt(norm2)
    lo_a, hi_a = _line_interval(p0, -al1, lo0, hi0, tiny)
    lo_b, hi_b = _line_interval(p1, al0, lo1, hi1, tiny)
    t_lo, t_hi = np.maximum(lo_a, lo_b), np.minimum(hi_a, hi_b)
    t = np.minimum(np.maximum(0.0, t_lo), t_hi)
    fits = nonzero & (t_lo <= t_hi)
    t[~fits] = 0.0
    # Clamped into the box, which rounding may have left by an ulp.
    l0 = np.minimum(np.maximum(p0 - t * al1, lo0), hi0)
    l1 = np.minimum(np.maximum(p1 + t * al0, lo1), hi1)
    w0 = c * l0 - s * l1
    w1 = s * l0 + c * l1
    fits &= (a0[line] * w0[:, None] + a1[line] * w1[:, None] <= thr[line]).all(axis=1)
    done = line[fits]
    out[done, 0], out[done, 1] = w0[fits], w1[fits]
    settled[done] = True
    return settled, out
