r"""QP backend interface and registry.

A backend solves a whole :class:`~cbf_ompl.qp.problem.QPProblem` batch. The
base class :class:`QPBackend` owns everything that must be the same for all
backends: input validation, skipping trivially infeasible problems, and
*verification* of what the solver returned. A solver's "solved" flag is not
trusted: ``x`` must satisfy every row and bound to a relative tolerance,

.. math::

    (G x - h)_i \le \varepsilon_{feas} (1 + |h_i|), \qquad
    (x - ub)_j,\ (lb - x)_j \le \varepsilon_{feas} (1 + |\text{bound}_j|),

and, when ``check_optimality`` is on and the backend reports multipliers,
the KKT residual of :meth:`~cbf_ompl.qp.problem.QPProblem.kkt_residual` must
be at most :math:`\varepsilon_{opt}`. A problem that fails is reported as
``"inaccurate"`` with a NaN ``x``.

Backends are looked up by name. Each backend module registers itself with
:func:`register_backend` when imported; :mod:`cbf_ompl.qp` imports them all
and records those whose optional package is missing, so that
:func:`get_backend` can say which package to install.
"""

from __future__ import annotations

import logging
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..exceptions import BackendError, CbfOmplError, ParameterError
from .problem import QPProblem
from .solution import BoolArray, FloatArray, IntArray, QPSolution, QPStatus

__all__ = [
    "DEFAULT_BACKEND",
    "QPBackend",
    "RawBatch",
    "available_backends",
    "check_known",
    "check_positive",
    "get_backend",
    "register_backend",
    "register_missing_backend",
    "solve_qp",
]

logger = logging.getLogger(__name__)

DEFAULT_BACKEND = "daqp"
"""Name of the backend :func:`solve_qp` uses when none is given."""

BackendFactory = Callable[..., "QPBackend"]


# Settings every backend accepts (see QPBackend).
_COMMON_SETTINGS = frozenset({"check_optimality", "feasibility_tol", "optimality_tol"})


def check_positive(field: str, value: Any) -> float:
    """Return ``value`` as a float if it is finite and > 0, else raise.

    Raises
    ------
    ParameterError
        Naming ``field``.
    """
    try:
        v = float(value)
    except (TypeError, ValueError) as e:
        raise ParameterError(field, value, "must be a positive number") from e
    if not (math.isfinite(v) and v > 0.0):
        raise ParameterError(field, value, "must be a positive finite number")
    return v


def check_known(backend: str, settings: Mapping[str, Any], allowed: Iterable[str]) -> None:
    """Reject settings a backend does not understand.

    Raises
    ------
    ParameterError
        Naming the first unknown key and listing the accepted ones.
    """
    allowed = set(allowed) | _COMMON_SETTINGS
    for key in settings:
        if key not in allowed:
            raise ParameterError(
                key,
                settings[key],
                f"is not a setting of QP backend {backend!r}; accepted: {', '.join(sorted(allowed))}",
            )


@dataclass(slots=True)
class RawBatch:
    """What a backend's batch loop fills in, before verification.

    ``x`` rows may hold anything where ``status`` is not ``SOLVED``; the base
    class overwrites them with NaN.
    """

    x: FloatArray
    status: list[QPStatus]
    iterations: IntArray | None = None
    z: FloatArray | None = None
    z_box: FloatArray | None = None
    #: Optional mask of ``status == SOLVED``, if the backend keeps one (saves
    #: a pass over ``status``); must match ``status`` exactly.
    solved: BoolArray | None = None

    @classmethod
    def empty(cls, problem: QPProblem) -> RawBatch:
        """Preallocate for ``problem``; every status starts as ``FAILED``.

        Iteration counts and multipliers are left ``None``: backends that
        report them attach their own buffers.
        """
        N = problem.num_problems
        return cls(
            x=np.empty((N, problem.num_variables)),
            status=[QPStatus.FAILED] * N,
        )


class QPBackend(ABC):
    r"""Solves batches of QPs; subclasses wrap one solver.

    Subclasses set :attr:`name` and implement :meth:`_solve_batch`; the public
    :meth:`solve` wraps it with validation and verification.

    Parameters
    ----------
    feasibility_tol
        :math:`\varepsilon_{feas}`, relative tolerance on every row and bound
        (see the module docstring). Default ``1e-7``.
    optimality_tol
        :math:`\varepsilon_{opt}`, tolerance on the relative KKT residual.
        Default ``1e-6``.
    check_optimality
        Whether to check the KKT conditions with the solver's multipliers.
        ``None`` (default) uses the backend's own default, which is on only
        for backends whose "solved" flag is known to be unreliable.
    """

    name: ClassVar[str]
    """Registry name of the backend."""

    check_optimality_default: ClassVar[bool] = False
    """Default of ``check_optimality`` for this backend."""

    def __init__(
        self,
        *,
        feasibility_tol: float = 1e-7,
        optimality_tol: float = 1e-6,
        check_optimality: bool | None = None,
    ) -> None:
        self.feasibility_tol = check_positive("feasibility_tol", feasibility_tol)
        self.optimality_tol = check_positive("optimality_tol", optimality_tol)
        if check_optimality is None:
            check_optimality = self.check_optimality_default
        if not isinstance(check_optimality, bool | np.bool_):
            raise ParameterError("check_optimality", check_optimality, "must be a bool or None")
        self.check_optimality = bool(check_optimality)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"

    def solve(self, problem: QPProblem, *, validate: bool = True) -> QPSolution:
        """Solve every problem of the batch.

        Parameters
        ----------
        problem
            The batch.
        validate
            Check shapes and finiteness first (default). Callers that build
            the arrays themselves in a hot loop (the CBF-QP filter) pass
            False; the solution is verified against the constraints either way.

        Returns
        -------
        QPSolution
            ``found[k]`` is True only if the solver succeeded *and* ``x[k]``
            passed verification. Infeasibility and per-problem solver
            exceptions are reported through ``status``, never raised.

        Raises
        ------
        ParameterError
            If ``problem`` is malformed.
        BackendError
            If the backend cannot be used at all.
        """
        if validate:
            problem.validate()
        skip = problem.trivially_infeasible()
        raw = self._solve_batch(problem, skip)
        return self._finish(problem, raw, skip)

    @abstractmethod
    def _solve_batch(self, problem: QPProblem, skip: BoolArray | None) -> RawBatch:
        """Run the solver on each problem ``k`` with ``skip[k]`` false.

        Must not raise for a single problem's failure: catch the solver's
        exception and set ``status[k] = QPStatus.ERROR``. Multipliers, if
        filled, follow the sign convention of
        :meth:`QPProblem.kkt_residual`.
        """

    def _retry(self, problem: QPProblem, raw: RawBatch, indices: IntArray) -> bool:
        """Second chance for problems whose claimed solution failed verification.

        A backend that can do better (e.g. drop a warm start) re-solves
        ``indices`` in place in ``raw`` and returns True; the default does
        nothing and returns False.
        """
        return False

    def _verified(self, problem: QPProblem, raw: RawBatch) -> BoolArray:
        """Which problems are solved *and* pass verification."""
        if raw.solved is not None:
            solved = raw.solved.copy()
        else:
            solved = np.array([s is QPStatus.SOLVED for s in raw.status], dtype=bool)
        if not solved.all():
            # Blank failed rows first: solvers may leave inf there, and
            # inf * 0 inside a matmul would warn.
            raw.x[~solved] = np.nan
            if not solved.any():
                return solved
        ok = problem.is_feasible(raw.x, self.feasibility_tol)
        if self.check_optimality and (raw.z is not None or problem.num_constraints == 0):
            ok &= problem.kkt_residual(raw.x, raw.z, raw.z_box) <= self.optimality_tol
        return solved & ok

    def _finish(self, problem: QPProblem, raw: RawBatch, skip: BoolArray | None) -> QPSolution:
        status = raw.status
        if skip is not None:
            for k in np.flatnonzero(skip):
                status[k] = QPStatus.INFEASIBLE
        found = self._verified(problem, raw)
        if not found.all():
            bad = np.flatnonzero(~found)
            bad = bad[[status[k] is QPStatus.SOLVED for k in bad]]
            if bad.size and self._retry(problem, raw, bad):
                raw.solved = None  # the retry may have changed statuses
                found = self._verified(problem, raw)
                bad = bad[[status[k] is QPStatus.SOLVED and not found[k] for k in bad]]
            if bad.size:
                logger.debug(
                    "%s: %d of %d solutions failed verification (problems %s)",
                    self.name,
                    bad.size,
                    len(status),
                    bad[:10].tolist(),
                )
                for k in bad:
                    status[k] = QPStatus.INACCURATE
            raw.x[~found] = np.nan
            for duals in (raw.z, raw.z_box):
                if duals is not None:
                    duals[~found] = np.nan
        return QPSolution(
            x=raw.x,
            found=found,
            status=tuple(status),
            backend=self.name,
            iterations=raw.iterations,
            z=raw.z,
            z_box=raw.z_box,
        )


_REGISTRY: dict[str, BackendFactory] = {}
# name -> (package, import error) for backends whose package is missing.
# A name ending in ":" stands for every name with that prefix.
_MISSING: dict[str, tuple[str, ImportError]] = {}
_INSTANCES: dict[tuple[str, tuple[tuple[str, Any], ...]], QPBackend] = {}


def register_backend(name: str, factory: BackendFactory, *, replace: bool = False) -> None:
    """Make a backend available under ``name``.

    Parameters
    ----------
    name
        Registry name, e.g. ``"daqp"``.
    factory
        Called as ``factory(**settings)`` by :func:`get_backend`; usually the
        backend class.
    replace
        Allow overwriting an existing registration.

    Raises
    ------
    ParameterError
        If ``name`` is empty or already registered and ``replace`` is False.
    """
    if not isinstance(name, str) or not name:
        raise ParameterError("name", name, "must be a non-empty string")
    if name in _REGISTRY and not replace:
        raise ParameterError("name", name, "is already registered; pass replace=True to override")
    _REGISTRY[name] = factory
    _MISSING.pop(name, None)
    # Cached instances may have come from the old factory.
    for key in [key for key in _INSTANCES if key[0] == name]:
        del _INSTANCES[key]


def register_missing_backend(name: str, package: str, error: ImportError) -> None:
    """Record that backend ``name`` needs ``package``, which failed to import.

    A ``name`` ending in ``":"`` covers every backend name with that prefix.
    """
    if name not in _REGISTRY:
        _MISSING[name] = (package, error)


def available_backends() -> list[str]:
    """Names of the usable backends, sorted."""
    return sorted(_REGISTRY)


def get_backend(name: str, **settings: Any) -> QPBackend:
    """Create a backend by name.

    Parameters
    ----------
    name
        A name from :func:`available_backends`.
    **settings
        Passed to the backend's constructor (see each backend's class).

    Returns
    -------
    QPBackend
        A new instance.

    Raises
    ------
    BackendError
        If ``name`` is unknown (the message lists the available names) or
        needs a package that is not installed (chained to the import error).
    ParameterError
        If a setting is unknown or invalid.
    """
    factory = _REGISTRY.get(name)
    if factory is None:
        missing = _MISSING.get(name)
        if missing is None and isinstance(name, str) and ":" in name:
            missing = _MISSING.get(name.split(":", 1)[0] + ":")
        if missing is not None:
            package, error = missing
            raise BackendError(
                f"QP backend {name!r} needs the optional package {package!r}, "
                f"which could not be imported ({error}); install it with pip install {package}"
            ) from error
        hint = ""
        if isinstance(name, str) and name.startswith("qpsolvers:"):
            hint = " (a qpsolvers solver is listed only once its own package is installed)"
        raise BackendError(
            f"unknown QP backend {name!r}; available: {', '.join(available_backends()) or '(none)'}{hint}"
        )
    try:
        return factory(**settings)
    except CbfOmplError:
        raise
    except ImportError as e:
        raise BackendError(
            f"QP backend {name!r} needs the optional package {e.name or '?'!r}, which could not be "
            f"imported ({e})"
        ) from e


def solve_qp(problem: QPProblem, backend: str = DEFAULT_BACKEND, **settings: Any) -> QPSolution:
    """Solve a batch with a cached backend instance.

    Instances are cached by ``(backend, settings)``, so repeated calls reuse
    solver workspaces (e.g. proxsuite's QP objects). The cache is not
    thread-safe; use one :func:`get_backend` instance per thread instead.

    Parameters
    ----------
    problem
        The batch.
    backend
        Backend name (default ``"daqp"``).
    **settings
        Backend settings; unhashable values bypass the cache.

    Returns
    -------
    QPSolution
    """
    key: tuple[str, tuple[tuple[str, Any], ...]] | None = (backend, tuple(sorted(settings.items())))
    try:
        instance = _INSTANCES.get(key)  # type: ignore[arg-type]
    except TypeError:
        key, instance = None, None
    if instance is None:
        instance = get_backend(backend, **settings)
        if key is not None:
            _INSTANCES[key] = instance
    return instance.solve(problem)
