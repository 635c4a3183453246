"""The goal the planner's iterations aim at: a disc in position (numpy only).

The problem definition's goal becomes one of these at the OMPL edge
(:func:`cbf_ompl.ompl_edge.problem_goal.goal_disc`); the iterations (both
loops) read only its centre and :attr:`GoalDisc.inner_radius`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "GOAL_SHRINK",
    "GoalDisc",
]

#: Relative amount by which the iterations' disc lies inside the goal's
#: threshold. OMPL's ``GoalRegion::isSatisfied`` is strict (``distance <
#: threshold``; a state at exactly the threshold fails, checked on the 2.0.1
#: wheel) while the iterations test ``d^2 <= r^2``. With ``r`` shrunk by
#: this much, ``d^2 <= r^2`` implies OMPL's ``sqrt(d^2) < threshold`` in
#: floating point, so a goal leaf of the tree is a goal state for OMPL.
GOAL_SHRINK = 1e-12


@dataclass(frozen=True)
class GoalDisc:
    """A goal region in position: the reference point within ``radius`` of ``center``.

    Attributes
    ----------
    center
        Centre (one entry per workspace dimension) [m].
    radius
        The goal's threshold [m]: a state is a goal state when its reference
        point is *closer* than this to the centre (OMPL's strict test).
    source
        What it was read from (``"GoalState"``, ``"PositionDiscGoal"``, ...), for messages.
    """

    center: tuple[float, ...]
    radius: float
    source: str = ""

    @property
    def inner_radius(self) -> float:
        """The radius the iterations test with ``d^2 <= r^2`` (see :data:`GOAL_SHRINK`)."""
        return self.radius * (1.0 - GOAL_SHRINK)

    def contains(self, points: ArrayLike) -> NDArray[np.bool_]:
        """Whether each point (``(N, dim)`` or ``(dim,)``) lies in the inner disc, shape ``(N,)``."""
        pts = np.asarray(points, dtype=float)
        if pts.ndim == 1:
            pts = pts[None, :]
        d = pts - np.asarray(self.center, dtype=float)[None, :]
        r = self.inner_radius
        return (d * d).sum(axis=1) <= r * r

    def gap(self, point: ArrayLike) -> float:
        """Distance from ``point`` to the disc (0 inside) [m]."""
        d = np.asarray(point, dtype=float) - np.asarray(self.center, dtype=float)
        return max(0.0, math.sqrt(float(d @ d)) - self.radius)
