"""The scene's goal disc as an OMPL goal for robots whose OMPL distance is not the position distance.

See :func:`cbf_ompl.ompl_edge.setups.make_goal` for when it is used.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import util as ou

from ..geometry.scene import Scene
from ..planning.reference_point import with_position
from ..robots import Robot

__all__ = [
    "OnceLogger",
    "PositionDiscGoal",
    "disc_point",
]

log = logging.getLogger(__name__)

# maxSampleCount of PositionDiscGoal. Planners that draw goal states through
# PlannerInputStates stop at this many per solve; BIT* draws them all up
# front (with 2**31 - 1 it never got past that loop), and its heuristics
# scan every goal vertex, so the count stays small.
_MAX_GOAL_SAMPLES = 100
# Rejection-sampling attempts for a free goal position before settling for a
# non-free one (check_problem guarantees that the disc has a free point).
_GOAL_SAMPLE_TRIES = 200


class OnceLogger:
    """Logs an error once per (place, exception type); callbacks run 1e4+ times."""

    def __init__(self) -> None:
        self._seen: set[tuple[str, str]] = set()

    def __call__(self, where: str, error: Exception) -> None:
        key = (where, type(error).__qualname__)
        if key not in self._seen:
            self._seen.add(key)
            log.error("%s failed (%s: %s); further such errors are not logged", where, key[1], error, exc_info=error)


def disc_point(rng: Any, c: tuple[float, ...], r: float) -> tuple[float, ...]:
    """A uniform point of the disc (2-D: radius-angle draws) or ball of radius ``r`` around ``c``, from an ``ou.RNG``."""
    if len(c) == 2:
        rad = r * math.sqrt(rng.uniform01())
        t = rng.uniformReal(-math.pi, math.pi)
        return (c[0] + rad * math.cos(t), c[1] + rad * math.sin(t))
    d = [rng.gaussian01() for _ in c]
    norm = math.sqrt(sum(v * v for v in d))
    if norm == 0.0:
        return c
    rad = r * rng.uniform01() ** (1.0 / len(c))
    return tuple(ci + rad * di / norm for ci, di in zip(c, d))


class PositionDiscGoal(ob.GoalSampleableRegion):
    """The scene's goal: the closed disc (3-D: ball) of ``goal_radius`` around ``goal``, in position.

    ``distanceGoal`` is the reference point's distance to the disc centre
    and the threshold is the radius, so ``isSatisfied`` holds exactly on
    the disc whatever the yaw or velocity (OMPL's test is strict: a point
    at exactly the radius is not in the goal). ``sampleGoal`` draws the other
    state components uniformly within the space's bounds (OMPL's uniform
    state sampler) and the position uniformly in the disc, rejecting
    positions that are not free.

    Parameters
    ----------
    si
        The space information (geometric or control).
    scene, robot
        The goal's scene and the robot whose state layout is used.

    Notes
    -----
    Checked on the OMPL 2.0.1 wheel with ``oc.RRT``, ``oc.KPIECE1``,
    ``oc.EST``, ``og.RRT``, ``og.RRTstar``, ``og.RRTConnect``, ``og.BITstar``
    and ``ompl.tools.Benchmark``. ``og.PRM`` / ``og.PRMstar`` deadlock (a
    helper thread calls the goal without the GIL).

    The callbacks never raise into OMPL: a failure is logged once and
    reported as an infinitely distant state or a sample at the disc centre.
    Random numbers come from an ``ou.RNG``, so ``ou.RNG.setSeed`` before
    building the setup makes goal samples reproducible.
    """

    def __init__(self, si: Any, scene: Scene, robot: Robot) -> None:
        super().__init__(si)
        self.scene = scene
        self.robot = robot
        self._center = tuple(float(v) for v in scene.goal)
        self._radius = float(scene.goal_radius)
        self.setThreshold(self._radius)
        self._position = robot.position_ompl
        self._sampler = si.allocStateSampler()
        self._rng = ou.RNG()
        self._log = OnceLogger()

    def position_disc(self) -> tuple[tuple[float, ...], float]:
        """``(centre, radius)``: how planners that aim at a position disc (ball in 3-D) read this goal.

        :func:`cbf_ompl.ompl_edge.problem_goal.goal_disc` reads any goal with
        this method; a user's own ``ob.GoalRegion`` whose ``distanceGoal`` is
        the reference point's distance to a centre can declare it the same way.
        """
        return self._center, self._radius

    def distanceGoal(self, state: Any) -> float:  # noqa: N802 - OMPL's name
        """Distance of the state's reference point to the goal centre [m]."""
        try:
            total = 0.0
            for p, c in zip(self._position(state), self._center, strict=True):
                d = p - c
                total += d * d
            return math.sqrt(total)
        except Exception as e:  # noqa: BLE001 - nothing may escape into OMPL
            self._log("PositionDiscGoal.distanceGoal", e)
            return math.inf

    def _draw(self) -> tuple[float, ...]:
        """A uniform point of the disc (2-D: the historic radius-angle draws) or ball."""
        return disc_point(self._rng, self._center, self._radius)

    def sample_position(self) -> tuple[float, ...]:
        """A uniform position in the disc (ball), free if one was found in a few tries."""
        p = self._center
        for _ in range(_GOAL_SAMPLE_TRIES):
            p = self._draw()
            if bool(self.scene.is_free(np.asarray(p, dtype=float)[None, :])[0]):
                break
        return p

    def sampleGoal(self, state: Any) -> None:  # noqa: N802 - OMPL's name
        """Write a random goal state into ``state``."""
        try:
            self._sampler.sampleUniform(state)
            q = with_position(self.robot, self.robot.state_from_ompl(state), self.sample_position())
            self.robot.state_to_ompl(q, state)
        except Exception as e:  # noqa: BLE001
            self._log("PositionDiscGoal.sampleGoal", e)
            try:
                q = with_position(self.robot, np.zeros(self.robot.state_dim), self._center)
                self.robot.state_to_ompl(q, state)
            except Exception:  # noqa: BLE001, S110 - already logged above
                pass

    def maxSampleCount(self) -> int:  # noqa: N802 - OMPL's name
        """At most 100 goal states per solve through ``PlannerInputStates`` (goal bias is not limited)."""
        return _MAX_GOAL_SAMPLES
