r"""The two parts of :meth:`~cbf_ompl.qp.problem.QPProblem.kkt_residual` beyond stationarity.

The multipliers a backend reports are checked for shape, and the
complementarity term :math:`\max_i \max(w_i^+ \rho^u_i, w_i^- \rho^l_i)`
is computed over the stacked bounds (the formula is in ``kkt_residual``'s
docstring).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import ParameterError
from .solution import FloatArray

if TYPE_CHECKING:
    from .problem import QPProblem

__all__ = [
    "complementarity",
    "multipliers",
]


def multipliers(
    problem: QPProblem, x: FloatArray, z: ArrayLike | None, z_box: ArrayLike | None
) -> tuple[FloatArray, FloatArray]:
    """Row and bound multipliers as ``(N, m)`` and ``(N, n)`` arrays (zeros where not given), shapes checked."""
    N, n = x.shape
    m = problem.num_constraints
    if z is None:
        if m:
            raise ParameterError("z", None, f"row multipliers of shape {(N, m)} are needed")
        zr = np.zeros((N, 0))
    else:
        zr = np.asarray(z, dtype=np.float64)
        if zr.shape != (N, m):
            raise ParameterError("z", zr.shape, f"must have shape (N, m) = {(N, m)}")
    if z_box is None:
        zb = np.zeros((N, n))
    else:
        zb = np.asarray(z_box, dtype=np.float64)
        if zb.shape != (N, n):
            raise ParameterError("z_box", zb.shape, f"must have shape (N, n) = {(N, n)}")
    return zr, zb


def complementarity(problem: QPProblem, x: FloatArray, zr: FloatArray, zb: FloatArray, has_box: bool) -> FloatArray:
    r"""Per problem, :math:`\max_i \max(w_i^+ \rho^u_i, w_i^- \rho^l_i)`."""
    y = np.matmul(problem.G, x[:, :, None])[:, :, 0]
    if has_box:
        y = np.concatenate((x, y), axis=1)
        w = np.concatenate((zb, zr), axis=1)
    else:
        w = zr
    uc, ru, lc, rl = problem.kkt_bounds
    comp = np.abs(uc - y)
    comp *= ru
    comp *= np.maximum(w, 0.0)
    low = np.abs(y - lc)
    low *= rl
    low *= np.maximum(-w, 0.0)
    np.maximum(comp, low, out=comp)
    return comp.max(axis=1)
