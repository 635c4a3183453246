"""Where a reported solution ends: no turning on the spot once inside the goal.

A goal leaf keeps the state its first edge gave it, heading included. When
rewiring later reaches that leaf by exact steering, the terminal connection
ends with a turn on the spot to the leaf's heading (turn, drive, turn): up
to several radians of motion, seconds of it, inside the goal disc, where
the goal is a position. :func:`trim_final_turn` drops that tail from the
reported path when the state it starts from already satisfies the goal. The
reference point does not move over the dropped steps, so the path's length
(and the tree's cost, its arc length) is unchanged, and every state kept was
already checked.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from ..robots import Robot

__all__ = [
    "STILL_TOLERANCE",
    "trim_final_turn",
]

FloatArray = NDArray[np.float64]

#: Reference-point motion [m] under which trailing steps count as standing
#: still (the terminal connection snaps its last state to the target, which
#: moves the point by rounding, ~1e-15 m).
STILL_TOLERANCE = 1e-9


def trim_final_turn(
    robot: Robot,
    states: FloatArray,
    inputs: FloatArray,
    durations: FloatArray,
    satisfied: Callable[[FloatArray], bool],
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The trajectory without its trailing steps on the spot, if they start inside the goal.

    Parameters
    ----------
    robot
        The robot (its reference point is :meth:`~cbf_ompl.robots.Robot.position`).
    states, inputs, durations
        ``(K + 1, n)``, ``(K, m)``, ``(K,)`` dense trajectory.
    satisfied
        The goal test on a state vector (the problem definition's goal).

    Returns
    -------
    states, inputs, durations
        Either the input arrays or their prefix up to the first state of
        the trailing run whose reference point stays within
        :data:`STILL_TOLERANCE` of the last one, when that state satisfies
        the goal.
    """
    if len(states) < 2:
        return states, inputs, durations
    pos = robot.position(np.asarray(states, dtype=float))
    still = np.linalg.norm(pos - pos[-1], axis=1) <= STILL_TOLERANCE
    j = len(states) - 1
    while j > 0 and still[j - 1]:
        j -= 1
    if j == len(states) - 1 or not satisfied(states[j]):
        return states, inputs, durations
    return states[: j + 1], inputs[:j], durations[:j]
