"""Batched QP solving for CBF-QP and CLF-CBF-QP steps.

Build a :class:`QPProblem` batch, then solve it with :func:`solve_qp` (the
default backend is ``"daqp"``) or with an instance from :func:`get_backend`.
Importing this package registers every backend whose package is installed;
:func:`available_backends` lists them.

>>> import numpy as np
>>> from cbf_ompl.qp import QPProblem, solve_qp
>>> prob = QPProblem.single(np.eye(2), [-1.0, -1.0], [[1.0, 1.0]], [1.0])
>>> solve_qp(prob).x.round(6).tolist()
[[0.5, 0.5]]
"""

from __future__ import annotations

from .backend import (
    DEFAULT_BACKEND,
    QPBackend,
    RawBatch,
    available_backends,
    get_backend,
    register_backend,
    register_missing_backend,
    solve_qp,
)
from .problem import QPProblem
from .solution import QPSolution, QPStatus

__all__ = [
    "DEFAULT_BACKEND",
    "QPBackend",
    "QPProblem",
    "QPSolution",
    "QPStatus",
    "RawBatch",
    "available_backends",
    "get_backend",
    "register_backend",
    "solve_qp",
]

# Optional backends, registered if their package imports (as qpsolvers does
# with its solvers); otherwise get_backend() names the package to install.
try:
    from . import daqp_backend  # noqa: F401
except ImportError as e:
    register_missing_backend("daqp", "daqp", e)
try:
    from . import proxqp_backend  # noqa: F401
except ImportError as e:
    register_missing_backend("proxqp", "proxsuite", e)
try:
    from . import qpsolvers_backend  # noqa: F401
except ImportError as e:
    register_missing_backend("qpsolvers:", "qpsolvers", e)
