r"""Backends through qpsolvers: any solver it has installed, one problem at a time.

Every solver in ``qpsolvers.available_solvers`` is registered as
``"qpsolvers:<solver>"``, and under its bare name too unless a native backend
already has it (``"daqp"`` and ``"proxqp"`` are this package's own, faster
paths). The names are fixed when this module is imported.

Each problem becomes ``qpsolvers.Problem(P, q, G', h')`` where the inactive
rows (:math:`h_i = +\infty`) are dropped and the finite bounds are appended
as rows,

.. math::

    G' = \begin{bmatrix} G_{\text{active}} \\ I_{U} \\ -I_{L} \end{bmatrix},
    \quad
    h' = \begin{bmatrix} h_{\text{active}} \\ ub_{U} \\ -lb_{L} \end{bmatrix},

with :math:`U, L` the coordinates whose bound is finite. Solvers differ in
how they treat infinities, and this form needs none; it also gives every
solver's multipliers one layout, mapped back to ``z`` and
:math:`z_{box} = z_U - z_L`.

Several solvers' defaults are loose (qpsolvers' ProxQP and OSQP return
answers off by up to ~1 flagged as found), so this backend checks the KKT
conditions by default; a feasibility check alone lets many of those through.
``found=False`` from qpsolvers does not say why, so it maps to ``"failed"``.
"""

from __future__ import annotations

import logging
from typing import Any, ClassVar

import numpy as np
import qpsolvers

from ..exceptions import BackendError
from .backend import QPBackend, RawBatch, available_backends, register_backend
from .problem import QPProblem
from .solution import BoolArray, QPStatus

__all__ = [
    "NATIVE_NAMES",
    "QpsolversBackend",
    "qpsolvers_backend_class",
]

logger = logging.getLogger(__name__)

PREFIX = "qpsolvers:"

NATIVE_NAMES = frozenset({"daqp", "proxqp"})
"""Bare names kept for this package's own backends, never given to qpsolvers."""


class QpsolversBackend(QPBackend):
    r"""Solve each problem with ``qpsolvers.solve_problem``.

    Use a registered subclass (through :func:`~cbf_ompl.qp.get_backend`);
    each fixes :attr:`solver`.

    Parameters
    ----------
    feasibility_tol, optimality_tol, check_optimality
        See :class:`~cbf_ompl.qp.backend.QPBackend`; ``check_optimality``
        defaults to True here.
    **solver_settings
        Forwarded to the solver by qpsolvers (e.g. ``eps_abs`` for OSQP or
        ProxQP); qpsolvers does not check their names.
    """

    name: ClassVar[str] = "qpsolvers"
    solver: ClassVar[str] = ""
    """The qpsolvers solver name."""
    check_optimality_default: ClassVar[bool] = True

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
        if self.solver not in qpsolvers.available_solvers:
            raise BackendError(
                f"qpsolvers has no installed solver {self.solver!r}; "
                f"installed: {', '.join(qpsolvers.available_solvers)}"
            )
        self.solver_settings: dict[str, Any] = dict(solver_settings)

    def _solve_batch(self, problem: QPProblem, skip: BoolArray | None) -> RawBatch:
        N, n, m = problem.num_problems, problem.num_variables, problem.num_constraints
        raw = RawBatch.empty(problem)
        P, q, G, h, lb, ub = problem.P, problem.q, problem.G, problem.h, problem.lb, problem.ub
        # Stack rows, then the finite upper and lower bounds, batch-wide; per
        # problem, a mask drops inactive rows and infinite bounds (a -inf row
        # never gets here, see QPProblem.trivially_infeasible).
        sides = [(b, sign) for b, sign in ((ub, 1.0), (lb, -1.0)) if b is not None]
        r = m + n * len(sides)
        G_all = np.empty((N, r, n))
        h_all = np.empty((N, r))
        keep_all = np.empty((N, r), dtype=bool)
        G_all[:, :m] = G
        np.less(h, np.inf, out=keep_all[:, :m])
        h_all[:, :m] = np.where(keep_all[:, :m], h, 0.0)
        for i, (bound, sign) in enumerate(sides):
            cols = slice(m + i * n, m + (i + 1) * n)
            G_all[:, cols] = sign * np.eye(n)
            np.isfinite(bound, out=keep_all[:, cols])
            h_all[:, cols] = np.where(keep_all[:, cols], sign * bound, 0.0)
        full: BoolArray = np.asarray(keep_all.all(axis=1))
        # qpsolvers has no common iteration count: raw.iterations stays None.
        status, xs = raw.status, raw.x
        z_all = np.zeros((N, r))
        solve_problem, Problem = qpsolvers.solve_problem, qpsolvers.Problem
        solver, settings = self.solver, self.solver_settings
        for k in range(N):
            if skip is not None and skip[k]:
                continue
            keep = None if full[k] else keep_all[k]
            Gk = G_all[k] if keep is None else G_all[k][keep]
            hk = h_all[k] if keep is None else h_all[k][keep]
            try:
                if Gk.shape[0]:
                    prob = Problem(P[k], q[k], Gk, hk)
                else:
                    prob = Problem(P[k], q[k])
                sol = solve_problem(prob, solver=solver, **settings)
            except Exception as e:  # noqa: BLE001 - reported per problem, by design
                logger.debug("qpsolvers/%s raised on problem %d: %r", solver, k, e)
                status[k] = QPStatus.ERROR
                continue
            if not sol.found or sol.x is None:
                status[k] = QPStatus.FAILED
                continue
            status[k] = QPStatus.SOLVED
            xs[k] = sol.x
            if Gk.shape[0]:
                # A solver without multipliers cannot be KKT-checked: NaN
                # makes check_optimality reject rather than trust it.
                zk = np.full(Gk.shape[0], np.nan) if sol.z is None else sol.z
                if keep is None:
                    z_all[k] = zk
                else:
                    z_all[k, keep] = zk
        raw.z = z_all[:, :m]
        if sides:
            z_box = np.zeros((N, n))
            for i, (_, sign) in enumerate(sides):
                z_box += sign * z_all[:, m + i * n : m + (i + 1) * n]
            raw.z_box = z_box
        return raw


def qpsolvers_backend_class(solver: str, name: str) -> type[QpsolversBackend]:
    """A :class:`QpsolversBackend` subclass fixed to ``solver``, registered as ``name``."""
    return type(
        f"QpsolversBackend_{solver}",
        (QpsolversBackend,),
        {"name": name, "solver": solver, "__module__": __name__, "__doc__": QpsolversBackend.__doc__},
    )


def _register_installed() -> None:
    for solver in qpsolvers.available_solvers:
        names = [PREFIX + solver]
        if solver not in NATIVE_NAMES and solver not in available_backends():
            names.append(solver)
        for name in names:
            register_backend(name, qpsolvers_backend_class(solver, name), replace=True)


_register_installed()
