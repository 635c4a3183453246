"""Steering results: how a trajectory ended, one trajectory, and a padded batch.

:class:`SteerStatus` is shared by the numpy reference and the native core
(the codes are the core's); :class:`Trajectory` is one steered trajectory
and :class:`SteeringResult` a batch of them padded to a common length, as
both implementations return it.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..robots.base import FloatArray

__all__ = [
    "SteerStatus",
    "SteeringResult",
    "Trajectory",
]


class SteerStatus(enum.IntEnum):
    """How a steered trajectory ended."""

    #: Still being integrated (never returned).
    RUNNING = 0
    #: Exploratory: the open-loop horizon was completed.
    COMPLETED = 1
    #: Exact: ended within the tolerance of the target.
    REACHED = 2
    #: The QP had no solution; the trajectory ends at its last safe state.
    INFEASIBLE = 3
    #: No (backtracked) step passed the safety gate; ends at the last safe state.
    UNSAFE_STEP = 4
    #: Exact: the step budget ran out before the tolerance was met.
    BUDGET_EXHAUSTED = 5
    #: Exact: the error stopped decreasing (a local minimum of the CLF-CBF-QP).
    #: Exploratory (``hold_steps``): held at a wall for that many steps in a row.
    STALLED = 6
    #: Exact: within tolerance, but the exact terminal connection was not admissible.
    CONNECTION_FAILED = 7
    #: The caller's stop condition fired (e.g. the planner's termination
    #: condition); the trajectory ends at its last safe state.
    INTERRUPTED = 8
    #: Exact: abandoned because it could no longer end below the caller's cost bound.
    PRUNED = 9


@dataclass(frozen=True)
class Trajectory:
    """One steered trajectory.

    Attributes
    ----------
    states
        ``(L, n)`` states, the start first.
    inputs
        ``(L - 1, m)`` physical inputs; ``inputs[k]`` is held for ``durations[k]``
        seconds from ``states[k]`` and yields ``states[k + 1]``.
    durations
        ``(L - 1,)`` step durations [s].
    status
        How it ended.
    arc_length
        Length of the reference point's polyline [m].
    min_barrier
        Smallest barrier value over all states (``inf`` with no barriers).
    qp_solves
        Steps that needed the QP: the unconstrained (or CLF-only) minimiser
        broke a row. Solved by the QP backend on the reference path; the
        native core tries its closed-form box optimum first, then its dense solver.
    error
        Final distance to the target (robot's :meth:`~cbf_ompl.robots.Robot.target_error`).
    """

    states: FloatArray
    inputs: FloatArray
    durations: FloatArray
    status: SteerStatus
    arc_length: float
    min_barrier: float
    qp_solves: int
    error: float

    @property
    def end(self) -> FloatArray:
        """Final state, ``(n,)``."""
        return self.states[-1]

    @property
    def num_steps(self) -> int:
        """Number of integration steps (``len(states) - 1``)."""
        return len(self.durations)

    @property
    def duration(self) -> float:
        """Total duration [s]."""
        return float(self.durations.sum())


@dataclass(frozen=True)
class SteeringResult:
    """A batch of steered trajectories, padded to a common length.

    Attributes
    ----------
    states
        ``(N, L, n)``; row ``i`` is valid up to ``num_states[i]`` (the rest
        repeats the last state).
    inputs, durations
        ``(N, L - 1, m)`` and ``(N, L - 1)``, zero past the end.
    num_states
        ``(N,)`` number of valid states (``>= 1``: the start).
    status
        ``(N,)`` :class:`SteerStatus` codes.
    arc_length, min_barrier, error
        ``(N,)`` floats, see :class:`Trajectory`.
    qp_solves
        ``(N,)`` integers.

    Notes
    -----
    Results of the native core (:attr:`~cbf_ompl.steering.ExploratorySteering.core`)
    evaluate ``min_barrier`` and ``error`` on first access, with the values
    an eager evaluation gives: from the steered runs themselves and a
    private copy of the targets, so changing the result's arrays or the
    caller's targets first changes nothing. Both are diagnostics (every state
    already passed the safety gate) that the planners never read, and
    evaluating them for every steering call was 16-20% of a planner's CPU
    time (``paper``, 1,500 iterations, ``benchmarks/profile_planner.py
    --no-profile``: CBF-RRT* 1.75-1.79 s eager, 1.34-1.48 s deferred).
    """

    states: FloatArray
    inputs: FloatArray
    durations: FloatArray
    num_states: NDArray[np.int64]
    status: NDArray[np.int8]
    arc_length: FloatArray
    min_barrier: FloatArray
    qp_solves: NDArray[np.int64]
    error: FloatArray

    @classmethod
    def _deferred(cls, evaluate: Callable[[], tuple[FloatArray, FloatArray]], **arrays: FloatArray) -> SteeringResult:
        """A result whose ``min_barrier`` and ``error`` are ``evaluate()``, computed on first access."""
        result = object.__new__(cls)
        for name, value in arrays.items():
            object.__setattr__(result, name, value)
        object.__setattr__(result, "_evaluate", evaluate)
        return result

    def __getattr__(self, name: str) -> FloatArray:
        # Python calls this only for attributes that are not set, so eager
        # results and every other field never come here.
        evaluate = self.__dict__.get("_evaluate")
        if evaluate is None or name not in ("min_barrier", "error"):
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        min_barrier, error = evaluate()
        object.__setattr__(self, "min_barrier", min_barrier)
        object.__setattr__(self, "error", error)
        self.__dict__.pop("_evaluate", None)
        return self.__dict__[name]  # type: ignore[no-any-return]

    def __getstate__(self) -> dict[str, object]:
        # Pickle and copy the values, not the evaluator (a closure over the steering object).
        self.min_barrier  # noqa: B018 - evaluates a deferred result
        return {k: v for k, v in self.__dict__.items() if k != "_evaluate"}

    def __len__(self) -> int:
        return len(self.num_states)

    @property
    def end_states(self) -> FloatArray:
        """Final state of each trajectory, ``(N, n)``."""
        return self.states[np.arange(len(self)), self.num_states - 1]

    @property
    def reached(self) -> NDArray[np.bool_]:
        """Exact steering: which trajectories ended within tolerance."""
        return self.status == SteerStatus.REACHED

    @property
    def total_steps(self) -> int:
        """Integration steps over the whole batch."""
        return int((self.num_states - 1).sum())

    def trajectory(self, i: int) -> Trajectory:
        """Trajectory ``i``, trimmed to its valid part (arrays are copies)."""
        n = int(self.num_states[i])
        return Trajectory(
            states=self.states[i, :n].copy(),
            inputs=self.inputs[i, : n - 1].copy(),
            durations=self.durations[i, : n - 1].copy(),
            status=SteerStatus(int(self.status[i])),
            arc_length=float(self.arc_length[i]),
            min_barrier=float(self.min_barrier[i]),
            qp_solves=int(self.qp_solves[i]),
            error=float(self.error[i]),
        )
