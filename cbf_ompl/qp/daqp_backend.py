r"""The ``"daqp"`` backend: DAQP's direct API, one call per problem.

DAQP is a dual active-set solver; for the planner's QPs (2-3 variables,
5-30 rows) one call costs a few microseconds, most of it Python overhead.
It solves

.. math::

    \min_x \tfrac12 x^\top H x + f^\top x \quad \text{s.t.} \quad
    b_{lower} \le \begin{bmatrix} I \\ A \end{bmatrix} x \le b_{upper},

where the first :math:`n` entries of the bound vectors are simple bounds on
:math:`x` and the rest belong to the rows of :math:`A`. So
:math:`b_{upper} = [ub; h]` and :math:`b_{lower} = [lb; -\infty]`; DAQP treats
infinite entries as absent. Its multipliers ``lam`` come in the same order,
signed (positive at an active upper side), which is exactly the
``(z_box, z)`` convention of :meth:`QPProblem.kkt_residual`.

Exit flags: 1 (optimal) and 2 (optimal with soft constraints, which we never
set) are success; -1 is infeasible, and then DAQP's ``x`` is meaningless but
not NaN, so it must never be passed on.
"""

from __future__ import annotations

import logging
from ctypes import c_int
from typing import Any, ClassVar

import daqp
import numpy as np

from .backend import QPBackend, RawBatch, check_known, register_backend
from .problem import QPProblem
from .solution import BoolArray, QPStatus

__all__ = [
    "DaqpBackend",
]

logger = logging.getLogger(__name__)

# DAQP's documented exit flags.
_EXITFLAG_STATUS: dict[int, QPStatus] = {
    2: QPStatus.SOLVED,  # soft optimal
    1: QPStatus.SOLVED,
    -1: QPStatus.INFEASIBLE,
    -2: QPStatus.FAILED,  # cycling
    -3: QPStatus.UNBOUNDED,
    -4: QPStatus.MAX_ITER,
    -5: QPStatus.FAILED,  # non-convex
    -6: QPStatus.FAILED,  # overdetermined initial active set
    -7: QPStatus.MAX_ITER,  # time limit
}

# The flags _EXITFLAG_STATUS maps to SOLVED.
_SOLVED_FLAGS = frozenset(f for f, s in _EXITFLAG_STATUS.items() if s is QPStatus.SOLVED)

_SOLVER_SETTINGS = frozenset(
    {
        "cycle_tol",
        "dual_tol",
        "eps_prox",
        "eta_prox",
        "iter_limit",
        "pivot_tol",
        "primal_tol",
        "progress_tol",
        "refactor_tol",
        "sing_tol",
        "time_limit",
        "zero_tol",
    }
)


class DaqpBackend(QPBackend):
    r"""Solve each problem with ``daqp.solve`` (the default backend).

    Parameters
    ----------
    feasibility_tol, optimality_tol, check_optimality
        See :class:`~cbf_ompl.qp.backend.QPBackend`. ``check_optimality``
        defaults to False: DAQP only reports success once the working set is
        primal and dual feasible, and ``x`` solves that set's KKT system
        exactly (errors around 1e-15 on the planner's problems).
    **solver_settings
        Passed to ``daqp.solve`` on every call: ``primal_tol``, ``dual_tol``,
        ``iter_limit``, ``eps_prox``, ... (DAQP's own defaults otherwise).
    """

    name: ClassVar[str] = "daqp"

    def __init__(
        self,
        *,
        feasibility_tol: float = 1e-7,
        optimality_tol: float = 1e-6,
        check_optimality: bool | None = None,
        **solver_settings: Any,
    ) -> None:
        super().__init__(
            feasibility_tol=feasibility_tol,
            optimality_tol=optimality_tol,
            check_optimality=check_optimality,
        )
        check_known(self.name, solver_settings, _SOLVER_SETTINGS)
        self.solver_settings: dict[str, Any] = dict(solver_settings)
        # daqp.solve insists on a C int array for sense; all zeros means
        # "plain inequality", and DAQP does not write to it.
        self._sense: dict[int, np.ndarray] = {}

    def _sense_for(self, size: int) -> np.ndarray:
        sense = self._sense.get(size)
        if sense is None:
            sense = self._sense[size] = np.zeros(size, dtype=c_int)
        return sense

    def _solve_batch(self, problem: QPProblem, skip: BoolArray | None) -> RawBatch:
        N, n = problem.num_problems, problem.num_variables
        raw = RawBatch.empty(problem)
        has_box = problem.lb is not None or problem.ub is not None
        upper, lower = problem.stacked_bounds
        sense = self._sense_for(upper.shape[1])
        settings = self.solver_settings
        solve = daqp.solve
        status = raw.status
        xs = raw.x
        iters = raw.iterations = np.zeros(N, dtype=np.int64)
        solved = raw.solved = np.zeros(N, dtype=bool)
        # DAQP returns lam as [bounds; rows]; writing it straight into one
        # (N, n + m) buffer and splitting afterwards saves a copy per problem.
        lam = np.zeros((N, upper.shape[1]))
        status_of = _EXITFLAG_STATUS.get
        ok_flags = _SOLVED_FLAGS
        # Iterating the arrays hands out the per-problem views without an
        # index operation each; the loop is the per-QP overhead.
        for k, (P_k, q_k, G_k, up_k, lo_k) in enumerate(zip(problem.P, problem.q, problem.G, upper, lower)):
            if skip is not None and skip[k]:
                continue
            try:
                if settings:
                    x, _, flag, info = solve(P_k, q_k, G_k, up_k, lo_k, sense, **settings)
                else:
                    x, _, flag, info = solve(P_k, q_k, G_k, up_k, lo_k, sense)
            except Exception as e:  # noqa: BLE001 - reported per problem, by design
                logger.debug("daqp raised on problem %d: %r", k, e)
                status[k] = QPStatus.ERROR
                continue
            iters[k] = info["iterations"]
            if flag in ok_flags:
                status[k] = QPStatus.SOLVED
                solved[k] = True
                xs[k] = x
                lam[k] = info["lam"]
            else:
                status[k] = status_of(flag, QPStatus.FAILED)
        if has_box:
            raw.z_box = lam[:, :n]
            raw.z = lam[:, n:]
        else:
            raw.z = lam
        return raw


register_backend(DaqpBackend.name, DaqpBackend)
