r"""The ``"proxqp"`` backend: proxsuite's dense ProxQP, reused across calls.

ProxQP is a proximal augmented-Lagrangian solver. Creating its dense ``QP``
object costs far more than solving one of the planner's tiny problems, so the
backend keeps the objects and feeds new data through ``update()``. The box is
folded into the inequality matrix,

.. math::

    C = \begin{bmatrix} I \\ G \end{bmatrix}, \quad
    l = \begin{bmatrix} lb \\ -\infty \end{bmatrix} \le C x \le
    u = \begin{bmatrix} ub \\ h \end{bmatrix},

because that is the formulation measured to be reliable with the dense
PrimalDualLDLT backend. The multipliers of :math:`C` come back signed
(positive at an active upper side), i.e. ``z = [z_box; z_rows]`` in the
convention of :meth:`QPProblem.kkt_residual`.

There is one ``QP`` object per *batch slot* and shape: in a lockstep batch,
slot ``k`` at one step usually continues slot ``k`` of the previous step, so
warm-starting from that slot's previous result helps, while warm-starting
from a neighbouring, unrelated problem of the batch would not.

ProxQP always returns an ``x``, also when it failed: only
``status == PROXQP_SOLVED`` counts. A warm start from a bad previous result
occasionally ends in a false ``PRIMAL_INFEASIBLE`` or ``MAX_ITER_REACHED``,
or in a "solved" answer that fails verification; by default such a problem
is solved once more by a fresh ``QP`` object (a cold start of the old one is
not enough, see :meth:`ProxqpBackend._cold_solve`). A fresh PrimalDualLDLT
object may still fail a feasible problem (nearly parallel rows with a tiny
or zero right-hand side, e.g. the unicycle's CBF-QP a hair outside an
obstacle: ``tests/test_cbf_qp.py``); such a problem gets one more fresh
object with the PrimalLDLT dense backend and no duality-gap stopping test,
which solves most of them (on 795 such unicycle CBF-QPs, all sent to a
fresh object: 109 failures with PrimalDualLDLT, 79 with PrimalLDLT, 11 with
PrimalLDLT without the duality-gap test). Its answer is verified like any.
"""

from __future__ import annotations

import logging
from typing import Any, ClassVar

import numpy as np
import proxsuite

from ..exceptions import ParameterError
from .backend import QPBackend, RawBatch, check_known, check_positive, register_backend
from .problem import QPProblem
from .solution import BoolArray, FloatArray, IntArray, QPStatus

__all__ = [
    "ProxqpBackend",
]

logger = logging.getLogger(__name__)

_proxqp = proxsuite.proxqp
_dense = _proxqp.dense

_STATUS: dict[Any, QPStatus] = {
    _proxqp.PROXQP_SOLVED: QPStatus.SOLVED,
    _proxqp.PROXQP_PRIMAL_INFEASIBLE: QPStatus.INFEASIBLE,
    # Only reachable with primal_infeasibility_solving, which we never set;
    # the problem is infeasible either way.
    _proxqp.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: QPStatus.INFEASIBLE,
    _proxqp.PROXQP_DUAL_INFEASIBLE: QPStatus.UNBOUNDED,
    _proxqp.PROXQP_MAX_ITER_REACHED: QPStatus.MAX_ITER,
    _proxqp.PROXQP_NOT_RUN: QPStatus.FAILED,
}

_INITIAL_GUESS = {
    "warm": _proxqp.WARM_START_WITH_PREVIOUS_RESULT,
    "cold": _proxqp.NO_INITIAL_GUESS,
    "equality": _proxqp.EQUALITY_CONSTRAINED_INITIAL_GUESS,
}

# Numeric proxsuite settings this backend sets, with the accurate defaults;
# proxsuite's own defaults (eps_abs 1e-5, no duality-gap check) return
# visibly wrong answers flagged as solved.
_NUMERIC_DEFAULTS: dict[str, float] = {
    "eps_abs": 1e-9,
    "eps_rel": 0.0,
    "eps_duality_gap_abs": 1e-9,
    "eps_duality_gap_rel": 0.0,
    "eps_primal_inf": 1e-12,
}


class ProxqpBackend(QPBackend):
    r"""Solve each problem with a reused dense proxsuite ``QP`` object.

    Parameters
    ----------
    feasibility_tol, optimality_tol, check_optimality
        See :class:`~cbf_ompl.qp.backend.QPBackend`. ``check_optimality``
        defaults to True: even with the accurate settings below, a
        warm-started solve occasionally stops "solved" with a multiplier of
        the wrong sign on a row whose other side is infinite (seen once in
        ~4000 random problems, ``x`` off by 1e-5). Such a problem is re-solved
        from a cold start before being reported ``"inaccurate"``.
    eps_abs, eps_rel
        ProxQP's absolute and relative stopping tolerances (1e-9, 0).
    eps_duality_gap_abs, eps_duality_gap_rel
        Duality-gap tolerances (1e-9, 0), checked because
        ``check_duality_gap`` is on.
    eps_primal_inf
        Primal infeasibility tolerance (1e-12); larger values make ProxQP
        declare feasible problems infeasible.
    max_iter
        Iteration limit per solve (300).
    initial_guess
        ``"warm"`` (previous result of the same batch slot, default),
        ``"cold"`` or ``"equality"``.
    cold_retry
        Solve once more with a fresh ``QP`` object when a solve fails or its
        answer fails verification (default True).
    check_duality_gap
        Stop only once the duality gap is small too (default True).
    """

    name: ClassVar[str] = "proxqp"
    check_optimality_default: ClassVar[bool] = True

    def __init__(
        self,
        *,
        feasibility_tol: float = 1e-7,
        optimality_tol: float = 1e-6,
        check_optimality: bool | None = None,
        max_iter: int = 300,
        initial_guess: str = "warm",
        cold_retry: bool = True,
        check_duality_gap: bool = True,
        **numeric: float,
    ) -> None:
        super().__init__(
            feasibility_tol=feasibility_tol,
            optimality_tol=optimality_tol,
            check_optimality=check_optimality,
        )
        check_known(
            self.name,
            numeric,
            {*_NUMERIC_DEFAULTS, "check_duality_gap", "cold_retry", "initial_guess", "max_iter"},
        )
        values = dict(_NUMERIC_DEFAULTS)
        for key, value in numeric.items():
            if key == "eps_rel" or key == "eps_duality_gap_rel":
                v = float(value)
                if not (0.0 <= v < 1.0):
                    raise ParameterError(key, value, "must be in [0, 1)")
                values[key] = v
            else:
                values[key] = check_positive(key, value)
        self.numeric_settings: dict[str, float] = values
        if isinstance(max_iter, bool) or not isinstance(max_iter, int | np.integer) or max_iter < 1:
            raise ParameterError("max_iter", max_iter, "must be a positive integer")
        self.max_iter = int(max_iter)
        if initial_guess not in _INITIAL_GUESS:
            raise ParameterError("initial_guess", initial_guess, f"must be one of {sorted(_INITIAL_GUESS)}")
        self.initial_guess = initial_guess
        self.cold_retry = bool(cold_retry)
        self.check_duality_gap = bool(check_duality_gap)
        # (n, rows of C) -> one QP object per batch slot, grown on demand.
        self._pool: dict[tuple[int, int], list[Any]] = {}
        # What _retry needs from the batch just solved.
        self._retry_state: tuple[list[Any], BoolArray | None, bool, int, FloatArray] = (
            [],
            None,
            False,
            0,
            np.empty((0, 0, 0)),
        )

    def _new_qp(self, n: int, rows: int, primal: bool = False) -> Any:
        kind = _dense.DenseBackend.PrimalLDLT if primal else _dense.DenseBackend.PrimalDualLDLT
        qp = _dense.QP(n, 0, rows, False, _dense.HessianType.Dense, kind)
        s = qp.settings
        for key, value in self.numeric_settings.items():
            setattr(s, key, value)
        # The fallback object stops on the residuals alone (module docstring).
        s.check_duality_gap = self.check_duality_gap and not primal
        s.max_iter = self.max_iter
        s.initial_guess = _INITIAL_GUESS[self.initial_guess]
        return qp

    def _slots(self, n: int, rows: int, count: int) -> list[Any]:
        pool = self._pool.setdefault((n, rows), [])
        while len(pool) < count:
            pool.append(None)  # created by the first init() on that slot
        return pool

    def _cold_solve(
        self, n: int, rows: int, P: FloatArray, q: FloatArray, C: FloatArray, lo: FloatArray, up: FloatArray
    ) -> Any:
        # A brand-new object, not a cold start of the old one: neither
        # NO_INITIAL_GUESS after update() nor a second init() resets all of
        # ProxQP's state. Measured: after an infeasible problem, a
        # NO_INITIAL_GUESS solve spun for 450k inner iterations on a trivial
        # one, and re-init()ed slots still ended PRIMAL_INFEASIBLE or
        # MAX_ITER on ~0.5% of random feasible problems that a fresh object
        # solves in ~12 iterations.
        qp = self._new_qp(n, rows)
        qp.init(P, q, None, None, C, lo, up)
        qp.solve()
        if qp.results.info.status != _proxqp.PROXQP_SOLVED:
            # Seen on feasible problems (module docstring); a PrimalLDLT object
            # solves most, and a truly infeasible one stays infeasible there.
            other = self._new_qp(n, rows, primal=True)
            other.init(P, q, None, None, C, lo, up)
            other.solve()
            other.results.info.iter += qp.results.info.iter
            if other.results.info.status == _proxqp.PROXQP_SOLVED:
                return other
        return qp

    def _solve_batch(self, problem: QPProblem, skip: BoolArray | None) -> RawBatch:
        N, n = problem.num_problems, problem.num_variables
        raw = RawBatch.empty(problem)
        has_box = problem.lb is not None or problem.ub is not None
        up, lo = problem.stacked_bounds
        rows = up.shape[1]
        C: FloatArray
        if has_box:
            C = np.empty((N, rows, n))
            C[:, :n] = np.eye(n)
            C[:, n:] = problem.G
        else:
            C = problem.G
        P, q = problem.P, problem.q
        pool = self._slots(n, rows, N)
        status, xs = raw.status, raw.x
        iters = raw.iterations = np.zeros(N, dtype=np.int64)
        zs = np.zeros((N, rows))
        solved = _proxqp.PROXQP_SOLVED
        retry = self.cold_retry
        cold_done = np.zeros(N, dtype=bool) if retry else None
        for k in range(N):
            if skip is not None and skip[k]:
                continue
            try:
                qp = pool[k]
                if qp is None:
                    qp = pool[k] = self._new_qp(n, rows)
                    qp.init(P[k], q[k], None, None, C[k], lo[k], up[k])
                else:
                    qp.update(H=P[k], g=q[k], C=C[k], l=lo[k], u=up[k])
                qp.solve()
                res = qp.results
                info = res.info
                its = info.iter
                if retry and info.status != solved:
                    qp = pool[k] = self._cold_solve(n, rows, P[k], q[k], C[k], lo[k], up[k])
                    cold_done[k] = True  # type: ignore[index]
                    res = qp.results
                    info = res.info
                    its += info.iter
                st = info.status
            except Exception as e:  # noqa: BLE001 - reported per problem, by design
                logger.debug("proxqp raised on problem %d: %r", k, e)
                status[k] = QPStatus.ERROR
                # The object may be in any state now; start afresh next time.
                pool[k] = None
                continue
            iters[k] = its
            if st == solved:
                status[k] = QPStatus.SOLVED
                # Assignment copies: res.x is overwritten by the next solve.
                xs[k] = res.x
                zs[k] = res.z
            else:
                status[k] = _STATUS.get(st, QPStatus.FAILED)
                # A failed solve leaves penalty parameters that poison the
                # next warm start on this slot: rebuild it next time.
                pool[k] = None
        if has_box:
            raw.z_box = zs[:, :n]
            raw.z = zs[:, n:]
        else:
            raw.z = zs
        self._retry_state = (pool, cold_done, has_box, n, C)
        return raw

    def _retry(self, problem: QPProblem, raw: RawBatch, indices: IntArray) -> bool:
        # Problems that already had their cold solve in the batch loop are
        # final; the others get a fresh object, like a failed warm start.
        pool, cold_done, has_box, n, C = self._retry_state
        if cold_done is None:
            return False
        up, lo = problem.stacked_bounds
        rows = up.shape[1]
        retried = False
        for k in indices:
            if cold_done[k]:
                continue
            try:
                qp = pool[k] = self._cold_solve(n, rows, problem.P[k], problem.q[k], C[k], lo[k], up[k])
            except Exception as e:  # noqa: BLE001 - reported per problem, by design
                logger.debug("proxqp raised on cold retry of problem %d: %r", k, e)
                raw.status[k] = QPStatus.ERROR
                pool[k] = None
                continue
            retried = True
            res = qp.results
            if raw.iterations is not None:
                raw.iterations[k] += res.info.iter
            if res.info.status == _proxqp.PROXQP_SOLVED:
                raw.x[k] = res.x
                if has_box:
                    raw.z_box[k] = res.z[:n]  # type: ignore[index]
                    raw.z[k] = res.z[n:]  # type: ignore[index]
                else:
                    raw.z[k] = res.z  # type: ignore[index]
            else:
                raw.status[k] = _STATUS.get(res.info.status, QPStatus.FAILED)
                pool[k] = None
        return retried


register_backend(ProxqpBackend.name, ProxqpBackend)
