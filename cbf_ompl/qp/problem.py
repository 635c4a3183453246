r"""Batched quadratic programs and the checks of a solver's answer.

A :class:`QPProblem` holds :math:`N` quadratic programs of one shape,

.. math::

    \min_{x \in \mathbb{R}^n} \ \tfrac12 x^\top P_k x + q_k^\top x
    \quad \text{s.t.} \quad G_k x \le h_k, \quad lb_k \le x \le ub_k,
    \qquad k = 1, \dots, N,

with :math:`G_k \in \mathbb{R}^{m \times n}`. A row with
:math:`h_{k,i} = +\infty` is inactive, and so is a bound at :math:`\pm\infty`.
The planner builds one such batch per lockstep step (a CBF-QP has
:math:`n = 2`, a CLF-CBF-QP :math:`n = 3`, and :math:`m` is the number of
barrier rows), and a :class:`~cbf_ompl.qp.backend.QPBackend` turns it into a
:class:`~cbf_ompl.qp.solution.QPSolution`.

The checks every backend applies to what a solver hands back live here:
:meth:`QPProblem.is_feasible` (primal feasibility to a relative tolerance)
and :meth:`QPProblem.kkt_residual` (first-order optimality, given
multipliers); :meth:`QPProblem.constraint_violation` reports the size of a
violation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import ParameterError
from . import kkt
from ._cached import cached_property
from .solution import BoolArray, FloatArray

__all__ = ["QPProblem"]

# Relative tolerance of the symmetry test on P. Backends read only one
# triangle (or P x directly), so an asymmetric P would be silently solved as
# a different problem by different backends; products such as A @ A.T are
# symmetric only up to rounding, hence a tolerance rather than equality.
_SYMMETRY_RTOL = 1e-9

# Magnitude at which infinite bounds are clipped where a scale 1 + |bound|
# or a slack must stay finite (constraint_violation, kkt_residual).
_BOUND_CLIP = 1e300


def _as_float(name: str, value: ArrayLike) -> FloatArray:
    try:
        return np.ascontiguousarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ParameterError(name, value, "must be convertible to a float array") from e


@dataclass(frozen=True, eq=False)
class QPProblem:
    r"""A batch of :math:`N` quadratic programs of the same shape.

    .. math::

        \min_x \ \tfrac12 x^\top P_k x + q_k^\top x
        \quad \text{s.t.} \quad G_k x \le h_k,\ lb_k \le x \le ub_k.

    Arrays are converted to C-contiguous ``float64`` on construction (no copy
    when they already are); shapes and values are checked by
    :meth:`validate`, which every backend calls before solving. Derived
    arrays (:attr:`stacked_bounds`) are computed once and cached, so do not
    modify the arrays in place after construction: build a new problem.

    Parameters
    ----------
    P
        Hessians, shape ``(N, n, n)``, symmetric and finite.
    q
        Linear costs, shape ``(N, n)``, finite.
    G
        Inequality matrices, shape ``(N, m, n)``, finite; ``m`` may be 0.
    h
        Inequality right-hand sides, shape ``(N, m)``. ``+inf`` marks an
        inactive row; ``-inf`` makes the problem infeasible; NaN is rejected.
    lb, ub
        Optional bounds on ``x``, shape ``(N, n)``; entries may be
        ``-inf``/``+inf`` for a free side. ``None`` means no bound.
    """

    P: FloatArray
    q: FloatArray
    G: FloatArray
    h: FloatArray
    lb: FloatArray | None = None
    ub: FloatArray | None = None

    def __post_init__(self) -> None:
        # object.__setattr__ because the dataclass is frozen; conversion is a
        # no-op for arrays that are already contiguous float64.
        for name in ("P", "q", "G", "h"):
            object.__setattr__(self, name, _as_float(name, getattr(self, name)))
        for name in ("lb", "ub"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _as_float(name, value))

    @classmethod
    def single(
        cls,
        P: ArrayLike,
        q: ArrayLike,
        G: ArrayLike,
        h: ArrayLike,
        lb: ArrayLike | None = None,
        ub: ArrayLike | None = None,
    ) -> QPProblem:
        """Build a batch of one from unbatched arrays.

        Parameters
        ----------
        P, q, G, h, lb, ub
            As in :class:`QPProblem` without the leading batch axis:
            ``P (n, n)``, ``q (n,)``, ``G (m, n)``, ``h (m,)``, ``lb, ub (n,)``.

        Returns
        -------
        QPProblem
            The problem with ``N = 1``.
        """
        return cls(
            P=np.asarray(P, dtype=np.float64)[None],
            q=np.asarray(q, dtype=np.float64)[None],
            G=np.asarray(G, dtype=np.float64)[None],
            h=np.asarray(h, dtype=np.float64)[None],
            lb=None if lb is None else np.asarray(lb, dtype=np.float64)[None],
            ub=None if ub is None else np.asarray(ub, dtype=np.float64)[None],
        )

    @property
    def num_problems(self) -> int:
        """Batch size :math:`N`."""
        return int(self.P.shape[0])

    @property
    def num_variables(self) -> int:
        """Number of variables :math:`n` of each problem."""
        return int(self.P.shape[-1])

    @property
    def num_constraints(self) -> int:
        """Number of general inequality rows :math:`m` (bounds not counted)."""
        return int(self.G.shape[1]) if self.G.ndim == 3 else 0

    def validate(self) -> None:
        """Check shapes and values.

        Raises
        ------
        ParameterError
            Naming the field: a wrong shape, an empty batch, a non-finite
            entry in ``P``, ``q`` or ``G``, a NaN in ``h``, ``lb`` or ``ub``,
            or an asymmetric ``P``.
        """
        # Backends call this on every solve, so each check is one or two
        # whole-array operations; locating the offending entry is left to the
        # failure path.
        P, q, G, h = self.P, self.q, self.G, self.h
        if P.ndim != 3 or P.shape[1] != P.shape[2]:
            raise ParameterError("P", P.shape, "must have shape (N, n, n)")
        N, n = P.shape[0], P.shape[1]
        if N < 1 or n < 1:
            raise ParameterError("P", P.shape, "needs N >= 1 problems of n >= 1 variables")
        if q.shape != (N, n):
            raise ParameterError("q", q.shape, f"must have shape (N, n) = {(N, n)}")
        if G.ndim != 3 or G.shape[0] != N or G.shape[2] != n:
            raise ParameterError("G", G.shape, f"must have shape (N, m, n) with N = {N}, n = {n}")
        m = G.shape[1]
        if h.shape != (N, m):
            raise ParameterError("h", h.shape, f"must have shape (N, m) = {(N, m)}")
        for name, bound in (("lb", self.lb), ("ub", self.ub)):
            if bound is not None and bound.shape != (N, n):
                raise ParameterError(name, bound.shape, f"must have shape (N, n) = {(N, n)}")

        for name, arr in (("P", P), ("q", q), ("G", G)):
            if not np.isfinite(arr).all():
                bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
                raise ParameterError(name, float(arr[bad]), f"must be finite (first at index {bad})")
        # P - P^T is exactly antisymmetric in floating point, so its max is
        # its largest magnitude; exactly symmetric P (the usual case) gives 0.
        asym = (P - P.transpose(0, 2, 1)).max()
        if asym > 0.0 and asym > _SYMMETRY_RTOL * (1.0 + np.abs(P).max()):
            raise ParameterError("P", float(asym), "must be symmetric (the value is max |P - P^T|)")
        self._infeasible_mask  # noqa: B018 - computed for its NaN check

    def trivially_infeasible(self) -> BoolArray | None:
        r"""Problems whose data alone make them infeasible.

        These are a row with :math:`h_i = -\infty`, or a bound with
        :math:`lb_j > ub_j`, :math:`lb_j = +\infty` or :math:`ub_j = -\infty`.
        Backends skip them rather than feed such infinities to a solver.

        Returns
        -------
        numpy.ndarray or None
            Boolean mask of shape ``(N,)``, or ``None`` when no problem of the
            batch is trivially infeasible (the common case, kept cheap).

        Raises
        ------
        ParameterError
            If ``h``, ``lb`` or ``ub`` contains NaN.
        """
        return self._infeasible_mask

    @cached_property
    def stacked_bounds(self) -> tuple[FloatArray, FloatArray]:
        r"""Bounds on :math:`(x, Gx)` as two ``(N, b + m)`` arrays.

        With :math:`b = n` when the problem has bounds (missing sides filled
        with :math:`\pm\infty`) and :math:`b = 0` otherwise,
        ``upper = [ub, h]`` and ``lower = [lb, -inf]``. This is the layout
        DAQP and ProxQP (with the box folded in) take, so backends and the
        verification share one copy.
        """
        N, n, m = self.num_problems, self.num_variables, self.num_constraints
        lb, ub = self.lb, self.ub
        if lb is None and ub is None:
            return self.h, np.full((N, m), -np.inf)
        upper = np.empty((N, n + m))
        lower = np.empty((N, n + m))
        upper[:, :n] = np.inf if ub is None else ub
        lower[:, :n] = -np.inf if lb is None else lb
        upper[:, n:] = self.h
        lower[:, n:] = -np.inf
        return upper, lower

    @cached_property
    def _infeasible_mask(self) -> BoolArray | None:
        upper, lower = self.stacked_bounds
        if upper.size == 0:
            return None
        # The comparisons are False for NaN, so NaN also takes the slow path.
        # Without bounds, lower is all -inf and only upper needs a look.
        if upper.min() > -np.inf and (
            (self.lb is None and self.ub is None) or (lower.max() < np.inf and (lower <= upper).all())
        ):
            return None
        for name, arr in (("h", self.h), ("lb", self.lb), ("ub", self.ub)):
            if arr is not None and np.isnan(arr).any():
                bad = tuple(int(i) for i in np.argwhere(np.isnan(arr))[0])
                raise ParameterError(name, float("nan"), f"must not be NaN (first at index {bad})")
        bad_rows = (upper == -np.inf) | (lower == np.inf) | (lower > upper)
        mask = bad_rows.any(axis=1)
        return mask if mask.any() else None

    def _check_x(self, x: ArrayLike) -> FloatArray:
        arr = np.asarray(x, dtype=np.float64)
        if arr.shape != (self.num_problems, self.num_variables):
            raise ParameterError(
                "x", arr.shape, f"must have shape (N, n) = {(self.num_problems, self.num_variables)}"
            )
        return arr

    def constraint_violation(self, x: ArrayLike, *, relative: bool = False) -> FloatArray:
        r"""Largest constraint violation of each problem at ``x``.

        .. math::

            v_k = \max\Big(0,\ \max_i \frac{(G_k x_k - h_k)_i}{s_i},\
            \max_j \frac{(x_k - ub_k)_j}{s_j},\
            \max_j \frac{(lb_k - x_k)_j}{s_j}\Big)

        with :math:`s = 1` (absolute) or :math:`s = 1 + |\text{rhs}|`
        (``relative=True``), so a tolerance means the same on rows of very
        different scale. Inactive (infinite) rows and bounds never count.

        Parameters
        ----------
        x
            Points, shape ``(N, n)``.
        relative
            Scale each row by one plus the magnitude of its right-hand side.

        Returns
        -------
        numpy.ndarray
            Shape ``(N,)``; 0 where ``x_k`` is feasible, NaN where ``x_k``
            contains NaN.
        """
        x = self._check_x(x)
        N = x.shape[0]
        # maximum() propagates NaN (a NaN x is never reported feasible). The
        # scale is clipped so that an inactive row gives 0 / 1e300 = 0 and a
        # -inf row inf / 1e300 = inf, never inf / inf.
        if self.G.shape[1]:
            v = np.maximum(np.matmul(self.G, x[:, :, None])[:, :, 0] - self.h, 0.0)
            if relative:
                v /= 1.0 + np.minimum(np.abs(self.h), _BOUND_CLIP)
            worst = v.max(axis=1)
        else:
            worst = np.zeros(N) + 0.0 * x.sum(axis=1)
        for bound, sign in ((self.ub, 1.0), (self.lb, -1.0)):
            if bound is None:
                continue
            vb = np.maximum(sign * (x - bound), 0.0)
            if relative:
                vb /= 1.0 + np.minimum(np.abs(bound), _BOUND_CLIP)
            worst = np.maximum(worst, vb.max(axis=1))
        return worst

    def is_feasible(self, x: ArrayLike, tol: float = 1e-7) -> BoolArray:
        r"""Whether each ``x_k`` satisfies every row and bound to a relative tolerance.

        .. math::

            lower_i - \varepsilon (1 + |lower_i|) \le (x, G x)_i \le
            upper_i + \varepsilon (1 + |upper_i|)

        over :attr:`stacked_bounds`; the same test as
        ``constraint_violation(x, relative=True) <= tol``, in fewer array
        operations because backends run it after every batch.

        Parameters
        ----------
        x
            Points, shape ``(N, n)``.
        tol
            :math:`\varepsilon`.

        Returns
        -------
        numpy.ndarray
            Boolean, shape ``(N,)``; False where ``x_k`` has NaN.
        """
        x = self._check_x(x)
        upper, lower = self.stacked_bounds
        if upper.shape[1] == 0:
            return np.asarray(~np.isnan(x).any(axis=1))
        if self._infeasible_mask is not None:
            # Thresholds of a -inf row or bound are -inf + inf; the answer
            # for those problems is False either way.
            with np.errstate(invalid="ignore"):
                return self._is_feasible(x, tol, upper, lower) & ~self._infeasible_mask
        return self._is_feasible(x, tol, upper, lower)

    def _is_feasible(self, x: FloatArray, tol: float, upper: FloatArray, lower: FloatArray) -> BoolArray:
        y = np.matmul(self.G, x[:, :, None])[:, :, 0]
        has_box = upper.shape[1] != y.shape[1]
        if has_box:
            y = np.concatenate((x, y), axis=1)
        t = np.abs(upper)
        t += 1.0
        t *= tol
        t += upper
        ok = y <= t
        if has_box:
            # Only the box has a lower side; the rows' is -inf. NaN in y
            # already failed the upper test.
            n = x.shape[1]
            lo = lower[:, :n]
            tl = np.abs(lo)
            tl += 1.0
            tl *= tol
            np.subtract(lo, tl, out=tl)
            ok[:, :n] &= x >= tl
        return ok.all(axis=1)

    def objective(self, x: ArrayLike) -> FloatArray:
        r"""Objective :math:`\tfrac12 x_k^\top P_k x_k + q_k^\top x_k` of each problem.

        Parameters
        ----------
        x
            Points, shape ``(N, n)``.

        Returns
        -------
        numpy.ndarray
            Shape ``(N,)``.
        """
        x = self._check_x(x)
        Px = np.matmul(self.P, x[:, :, None])[:, :, 0]
        return np.einsum("ki,ki->k", x, 0.5 * Px + self.q)
    def kkt_residual(
        self,
        x: ArrayLike,
        z: ArrayLike | None,
        z_box: ArrayLike | None = None,
    ) -> FloatArray:
        r"""Relative residual of the KKT conditions at ``(x, z, z_box)``.

        With row multipliers :math:`z` and signed bound multipliers
        :math:`z_{box}` (positive where the upper bound is active, negative
        where the lower one is), stack :math:`w = (z_{box}, z)` against
        :math:`y = (x, Gx)` and its bounds ``lower <= y <= upper`` (see
        :attr:`stacked_bounds`). The optimality conditions are

        .. math::

            P x + q + G^\top z + z_{box} = 0, \qquad
            w_i^+ (upper_i - y_i) = 0, \qquad w_i^- (y_i - lower_i) = 0,

        with :math:`w^\pm = \max(\pm w, 0)`, plus primal feasibility (see
        :meth:`is_feasible`). On an infinite side the multiplier itself must
        vanish, which is dual feasibility (e.g. :math:`z \ge 0` on rows
        with no lower side). This returns, per problem,

        .. math::

            \frac{\max\big(\|Px + q + G^\top z + z_{box}\|_\infty,\
            \max_i w_i^+ \rho^u_i,\ \max_i w_i^- \rho^l_i\big)}
            {1 + \max(\|Px\|_\infty, \|q\|_\infty, \|G^\top z\|_\infty,
            \|z_{box}\|_\infty)},
            \qquad
            \rho^u_i = \frac{|upper_i - y_i|}{1 + |upper_i|},

        and likewise :math:`\rho^l`; :math:`\rho = 1` on an infinite side
        (computed by clipping the bound at :math:`\pm 10^{300}`).

        Parameters
        ----------
        x
            Points, shape ``(N, n)``.
        z
            Row multipliers, shape ``(N, m)`` (may be ``None`` when ``m = 0``).
        z_box
            Bound multipliers, shape ``(N, n)``, or ``None`` for zero.

        Returns
        -------
        numpy.ndarray
            Shape ``(N,)``; NaN where the inputs contain NaN.

        Raises
        ------
        ParameterError
            If a multiplier array has the wrong shape.
        """
        x = self._check_x(x)
        zr, zb = kkt.multipliers(self, x, z, z_box)
        Px = np.matmul(self.P, x[:, :, None])[:, :, 0]
        Gtz = np.matmul(self.G.transpose(0, 2, 1), zr[:, :, None])[:, :, 0]
        parts = np.concatenate((Px, self.q, Gtz, zb), axis=1)
        scale = np.abs(parts).max(axis=1)
        scale += 1.0
        worst = np.abs(Px + self.q + Gtz + zb).max(axis=1)
        rows = self.stacked_bounds[0].shape[1]
        has_box = rows != self.num_constraints
        if rows:
            np.maximum(worst, kkt.complementarity(self, x, zr, zb, has_box), out=worst)
        if not has_box and z_box is not None:
            # Multipliers of bounds the problem does not have: pure dual
            # infeasibility.
            np.maximum(worst, np.abs(zb).max(axis=1), out=worst)
        return worst / scale

    @cached_property
    def kkt_bounds(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """:attr:`stacked_bounds` clipped to :math:`\\pm 10^{300}`, and their scales :math:`1 / (1 + |b|)`.

        Returned as ``(upper, 1 / (1 + |upper|), lower, 1 / (1 + |lower|))``
        for the complementarity term of :meth:`kkt_residual`: an infinite
        side yields a finite slack whose relative size is 1.
        """
        upper, lower = self.stacked_bounds
        uc = np.clip(upper, -_BOUND_CLIP, _BOUND_CLIP)
        lc = np.clip(lower, -_BOUND_CLIP, _BOUND_CLIP)
        ru = 1.0 / (1.0 + np.abs(uc))
        rl = 1.0 / (1.0 + np.abs(lc))
        return uc, ru, lc, rl
