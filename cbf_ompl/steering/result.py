"""How a steered trajectory ended (shared by the numpy reference and the native core; the codes are the core's)."""

from __future__ import annotations

import enum

__all__ = [
    "SteerStatus",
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
    STALLED = 6
    #: Exact: within tolerance, but the exact terminal connection was not admissible.
    CONNECTION_FAILED = 7
    #: The caller's stop condition fired (e.g. the planner's termination
    #: condition); the trajectory ends at its last safe state.
    INTERRUPTED = 8
    #: Exact: abandoned because it could no longer end below the caller's cost bound.
    PRUNED = 9
