"""Outcomes of a batch of quadratic programs: :class:`QPStatus` per problem and :class:`QPSolution`."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "BoolArray",
    "FloatArray",
    "IntArray",
    "QPSolution",
    "QPStatus",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


class QPStatus(StrEnum):
    """Outcome of one QP of a batch.

    Members compare equal to their string values, so
    ``solution.status[k] == "solved"`` works.
    """

    SOLVED = "solved"
    """The backend converged and the returned ``x`` passed verification."""
    INFEASIBLE = "infeasible"
    """The constraints were detected to be inconsistent."""
    UNBOUNDED = "unbounded"
    """The objective is unbounded below (only with a singular ``P``)."""
    MAX_ITER = "max_iter"
    """The backend hit its iteration or time limit."""
    INACCURATE = "inaccurate"
    """The backend claimed success but ``x`` failed verification."""
    FAILED = "failed"
    """The backend gave up without a more specific reason."""
    ERROR = "error"
    """The backend raised an exception on this problem."""

@dataclass(frozen=True, eq=False)
class QPSolution:
    """Solutions of a :class:`QPProblem` batch.

    Parameters
    ----------
    x
        Solutions, shape ``(N, n)``; a row is NaN wherever ``found`` is
        False, so a failed solve can never be used by accident.
    found
        Shape ``(N,)``: True exactly where ``status`` is ``"solved"``.
    status
        One :class:`QPStatus` (a ``str``) per problem.
    backend
        Name of the backend that produced this solution.
    iterations
        Iterations spent per problem, shape ``(N,)``, when the backend
        reports them (0 for problems it skipped).
    z
        Row multipliers, shape ``(N, m)``, NaN where not found, when the
        backend reports them.
    z_box
        Signed bound multipliers, shape ``(N, n)`` (positive at an active
        upper bound), when the backend reports them and the problem has
        bounds.
    """

    x: FloatArray
    found: BoolArray
    status: tuple[str, ...]
    backend: str
    iterations: IntArray | None = None
    z: FloatArray | None = None
    z_box: FloatArray | None = None

    @property
    def num_problems(self) -> int:
        """Batch size :math:`N`."""
        return int(self.x.shape[0])
