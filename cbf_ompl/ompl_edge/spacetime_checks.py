"""The space-time setup's validity checker, motion validator and goal (moving scenes).

See :mod:`cbf_ompl.ompl_edge.spacetime` for the space, the speed limit and
the state access these build on; :func:`~cbf_ompl.ompl_edge.setups.make_geometric_setup`
installs them on a moving scene.
"""

from __future__ import annotations

import math
import weakref
from typing import Any

from ompl import base as ob
from ompl import util as ou

from ..geometry.scene import Scene
from ..planning.reference_point import with_position
from ..robots import Robot
from .goal import OnceLogger, disc_point
from .spacetime import _TIME, SPEED_RTOL, StateReader, min_duration, timed_questions, write_state
from .validity import SpaceInformationRef

__all__ = [
    "SpaceTimeGoal",
    "SpaceTimeMotionValidator",
    "SpaceTimeValidityChecker",
]

# Attempts to draw a goal state free at its time before keeping a non-free one.
_GOAL_SAMPLE_TRIES = 100
_MAX_GOAL_SAMPLES = 100


class SpaceTimeValidityChecker(ob.StateValidityChecker):
    """A space-time state is valid when the robot's limits hold and its reference point is free at its time.

    Free as :func:`cbf_ompl.geometry.timed.point_free_at` says: inside the
    bounds (inclusive), every obstacle where it is at that time strictly
    outside. Times outside ``[0, horizon]`` are invalid.

    Parameters
    ----------
    si
        The space information it is installed on.
    scene, robot
        Whose free space and state layout it checks.
    horizon
        The last time [s] a state may have.
    """

    def __init__(self, si: Any, scene: Scene, robot: Robot, horizon: float) -> None:
        super().__init__(si)
        self.scene = scene
        self.robot = robot
        self.horizon = float(horizon)
        self._point_free, _ = timed_questions(scene)
        self._position = robot.position_ompl
        self._limits_ok = robot.state_limits_ok_ompl
        self._read = StateReader(si.getStateSpace(), 1)
        self._log = OnceLogger()

    def isValid(self, state: Any) -> bool:  # noqa: N802 - OMPL's name
        """Whether ``state`` is valid (see the class docstring)."""
        try:
            state = self._read(state)
            t = float(state[_TIME].position)
            if not 0.0 <= t <= self.horizon:
                return False
            q = state[0]
            return bool(self._limits_ok(q) and self._point_free(self._position(q), t))
        except Exception as e:  # noqa: BLE001 - nothing may escape into OMPL
            self._log("SpaceTimeValidityChecker.isValid", e)
            return False


class SpaceTimeMotionValidator(ob.MotionValidator):
    r"""Motions in space-time: forward in time, within the speed limit, free at their times.

    ``checkMotion(s1, s2)`` holds when :math:`t_2 \ge t_1`, the robot can
    cover the step in :math:`t_2 - t_1` (:func:`min_duration`, with the
    relative slack :data:`SPEED_RTOL`), the robot's limits hold at ``s2``, and
    the straight segment from ``s1``'s to ``s2``'s reference point, at the
    linearly interpolated times, is free (exact; OMPL's interpolation of
    ``ob.SpaceTimeStateSpace`` is that segment). ``s1`` is assumed valid, as
    OMPL's own validators do. A wait (same position, later time) is a motion.

    When the installed validity checker is not a
    :class:`SpaceTimeValidityChecker` of this scene (a user replaced it), the
    motion must also pass that checker at ``s2`` and at the states OMPL's
    discrete validator would check (``validSegmentCount``).

    Notes
    -----
    The OMPL 2.0.1 wheel routes the 3-argument ``checkMotion`` to this same
    method; ``lastValid`` is then not written.
    """

    def __init__(self, si: Any, scene: Scene, robot: Robot) -> None:
        super().__init__(si)
        self.scene = scene
        self.robot = robot
        _, self._segment_free = timed_questions(scene)
        self._position = robot.position_ompl
        self._limits_ok = robot.state_limits_ok_ompl
        self._si_ref: weakref.ref[SpaceInformationRef] | None = None
        self._scratch: Any = None
        self._read = StateReader(si.getStateSpace(), 2)
        self._log = OnceLogger()

    def watch_checker(self, owner: SpaceInformationRef) -> None:
        """Honour the validity checker installed on ``owner.si`` (held weakly; the setup keeps ``owner``)."""
        self._si_ref = weakref.ref(owner)

    def motion_ok(self, s1: Any, s2: Any) -> bool:
        """The space-time test alone (time order, speed, limits at ``s2``, the segment free at its times)."""
        s1, s2 = self._read(s1, 0), self._read(s2, 1)
        t1 = float(s1[_TIME].position)
        t2 = float(s2[_TIME].position)
        if not t2 >= t1:
            return False
        q1, q2 = s1[0], s2[0]
        if not self._limits_ok(q2):
            return False
        p1, p2 = self._position(q1), self._position(q2)
        if min_duration(self.robot, p1, p2) > (t2 - t1) * (1.0 + SPEED_RTOL):
            return False
        return bool(self._segment_free(p1, t1, p2, t2))

    def checkMotion(self, s1: Any, s2: Any, *rest: Any) -> bool:  # noqa: N802 - OMPL's name
        """Whether the motion ``s1 -> s2`` is valid (see the class docstring)."""
        try:
            if not self.motion_ok(s1, s2):
                return False
            owner = self._si_ref() if self._si_ref is not None else None
            if owner is None:
                return True
            checker = owner.si.getStateValidityChecker()
            if isinstance(checker, SpaceTimeValidityChecker) and checker.scene is self.scene:
                return True
            return self._installed_checker_motion(owner.si, s1, s2)
        except Exception as e:  # noqa: BLE001 - nothing may escape into OMPL
            self._log("SpaceTimeMotionValidator.checkMotion", e)
            return False

    def _installed_checker_motion(self, si: Any, s1: Any, s2: Any) -> bool:
        if not si.isValid(s2):
            return False
        space = si.getStateSpace()
        n = int(space.validSegmentCount(s1, s2))
        if self._scratch is None:
            self._scratch = si.allocState()
        for k in range(1, n):
            space.interpolate(s1, s2, k / n, self._scratch)
            if not si.isValid(self._scratch):
                return False
        return True


class SpaceTimeGoal(ob.GoalSampleableRegion):
    r"""The scene's goal disc (3-D: ball) in position, at any time: a space-time goal region.

    ``distanceGoal`` is the reference point's distance to the disc centre,
    the threshold the radius (time plays no part: the goal is reached at
    any time). ``sampleGoal`` (what ``og.RRTConnect`` roots its goal tree at,
    and goal bias draws) writes a position uniform in the disc, the robot's
    other components uniform in their bounds, and a time uniform in
    :math:`[t_{lo}(p), T]`: :math:`t_{lo}` the shortest time in which the robot
    can get from the start to that position (:func:`min_duration`), ``T`` the
    horizon. Earlier goal states could not be reached; later ones are
    outside the space. A draw free at its time is kept (a few tries).

    Parameters
    ----------
    si
        The space information of the space-time space.
    scene, robot
        The goal's scene and the robot's state layout.
    horizon
        The time horizon [s].
    """

    def __init__(self, si: Any, scene: Scene, robot: Robot, horizon: float) -> None:
        super().__init__(si)
        self.scene = scene
        self.robot = robot
        self.horizon = float(horizon)
        self._center = tuple(float(v) for v in scene.goal)
        self._radius = float(scene.goal_radius)
        self._start = tuple(float(v) for v in scene.start[: scene.dim])
        self.setThreshold(self._radius)
        self._position = robot.position_ompl
        self._sampler = si.allocStateSampler()
        self._rng = ou.RNG()
        self._point_free, _ = timed_questions(scene)
        self._read = StateReader(si.getStateSpace(), 1)
        self._log = OnceLogger()

    def position_disc(self) -> tuple[tuple[float, ...], float]:
        """``(centre, radius)`` of the goal in position (as :class:`~cbf_ompl.ompl_edge.goal.PositionDiscGoal`)."""
        return self._center, self._radius

    def distanceGoal(self, state: Any) -> float:  # noqa: N802 - OMPL's name
        """Distance of the state's reference point to the goal centre [m]."""
        try:
            return math.dist(self._position(self._read(state)[0]), self._center)
        except Exception as e:  # noqa: BLE001 - nothing may escape into OMPL
            self._log("SpaceTimeGoal.distanceGoal", e)
            return math.inf

    def _draw(self, own: Any) -> bool:
        self._sampler.sampleUniform(own)
        p = disc_point(self._rng, self._center, self._radius)
        lo = min(min_duration(self.robot, self._start, p), self.horizon)
        t = self._rng.uniformReal(lo, self.horizon) if lo < self.horizon else self.horizon
        q = with_position(self.robot, self.robot.state_from_ompl(own[0]), p)
        write_state(self.robot, q, t, own)
        return self._point_free(p, t)

    def sampleGoal(self, state: Any) -> None:  # noqa: N802 - OMPL's name
        """Write a random goal state into ``state`` (see the class docstring)."""
        try:
            # Drawn in a state of one's own, then copied by the space (see StateReader).
            own = self._read.states[0]
            for _ in range(_GOAL_SAMPLE_TRIES):
                if self._draw(own):
                    break
            self._read.space.copyState(state, own)
        except Exception as e:  # noqa: BLE001
            self._log("SpaceTimeGoal.sampleGoal", e)

    def maxSampleCount(self) -> int:  # noqa: N802 - OMPL's name
        """At most 100 goal states per solve through ``PlannerInputStates``."""
        return _MAX_GOAL_SAMPLES
