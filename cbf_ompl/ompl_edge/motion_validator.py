"""Exact motion validation for OMPL planners: the straight segment between two states in closed form.

See :mod:`cbf_ompl.ompl_edge.setups` for how the setups install it.
"""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np
from ompl import base as ob

from ..geometry.scene import Scene
from ..robots import Robot

from .goal import OnceLogger
from .validity import SceneValidityChecker, SpaceInformationRef, same_free_space, same_robot

__all__ = [
    "ExactMotionValidator",
]

class ExactMotionValidator(ob.MotionValidator):
    """Closed-form straight-segment check of the reference point, in 2-D and 3-D.

    ``checkMotion(s1, s2)`` holds when the robot's limits hold at ``s2``
    and the whole segment between the reference points of ``s1`` and
    ``s2`` lies in the bounds (inclusive) and strictly outside every
    inflated ellipse. ``s1`` is assumed valid, as OMPL's own validators do.

    **The installed validity checker is honoured.** When the space
    information's checker is not this scene's
    :class:`~cbf_ompl.ompl_edge.validity.SceneValidityChecker` (a user called
    ``ss.setStateValidityChecker(...)`` after building the setup, or built
    the setup by hand), a motion must also pass that checker the way OMPL's
    ``DiscreteMotionValidator`` checks it: ``si.isValid`` at ``s2`` and at
    ``space.validSegmentCount(s1, s2) - 1`` interpolated states. So a stock
    planner never gets a motion from this validator that the setup's own
    checker rejects at ``s2`` or at those states; the closed-form scene test
    stays exact, the user's checker is as exact as its sampling. When the
    checker is the scene's own (the same object, told by identity), the
    second check is skipped: it is implied by the closed form. The
    validator sees the installed checker through the setup
    (:meth:`watch_checker`, which the setups call); a validator without one,
    or whose setup is gone, checks the closed form only.

    The segment test is the native core's exact segment minimum of every
    barrier (``segment_free_one`` of
    :meth:`~cbf_ompl.geometry.scene.Scene.native_scene`): the arithmetic of the
    steering gate and of :meth:`~cbf_ompl.geometry.scene.Scene.segment_free`,
    in any dimension. On a 2-D map scene it is the closed form in plain Python
    floats over the barriers near the segment, plus the map's own test.

    Parameters
    ----------
    si
        The space information.
    scene, robot
        Obstacles, bounds and the state layout.

    Notes
    -----
    The OMPL 2.0.1 wheel routes the C++ overload
    ``checkMotion(s1, s2, lastValid)`` (used by e.g. KPIECE1) to this same
    two-argument method; ``lastValid`` is then left as the planner
    initialised it.
    """

    def __init__(self, si: Any, scene: Scene, robot: Robot) -> None:
        super().__init__(si)
        # The protected si_ is not reachable from Python, and holding si here
        # would be a cycle through C++ (see SpaceInformationRef).
        self._si_ref: weakref.ref[SpaceInformationRef] | None = None
        # The checker last found to be this scene's (its identity is the fast test).
        self._own_checker: Any = None
        self._scratch: Any = None
        self.scene = scene
        self.robot = robot
        self._position = robot.position_ompl
        self._limits_ok = robot.state_limits_ok_ompl
        self._native = scene.native_scene()
        self._coeffs: list[tuple[float, float, float, float, float]] = []
        # The plain-float closed form: 2-D scenes whose barriers are all the ellipse family's.
        ellipses = scene.obstacle_barrier()
        self._closed_form = scene.dim == 2 and all(
            b is ellipses or b.num_barriers == 0 for b in scene.obstacle_barriers()
        )
        if self._closed_form and (scene.map is not None or self._native is None):
            (self._x_lo, self._x_hi), (self._y_lo, self._y_hi) = scene.bounds
            bar = scene.obstacle_barrier()
            self._coeffs = [
                (float(c[0]), float(c[1]), float(E[0, 0]), float(E[0, 1]), float(E[1, 1]))
                for c, E in zip(bar.centers, bar.E)
            ]
        # On a map scene only the barriers near the segment are evaluated
        # (the cover index proves the others exceed the strict floor there).
        self._map = scene.map_free_space()
        self._n_obstacles = len(scene.obstacles)
        self._log = OnceLogger()

    def _coeffs_near(self, x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float, float, float, float]]:
        if self._map is None:
            return self._coeffs
        box = (min(x0, x1), max(x0, x1), min(y0, y1), max(y0, y1))
        return [self._coeffs[k] for k in self._map.barrier_indices_near(self._n_obstacles, box)]

    def segment_free_between(self, p0: tuple[float, ...], p1: tuple[float, ...]) -> bool:
        """Whether the segment between two reference points (``dim`` floats each) is free (exact)."""
        if self.scene.map is None and self._native is not None:
            return bool(self._native.segment_free_one(p0, p1))
        if self._closed_form:
            return self.segment_free(p0[0], p0[1], p1[0], p1[1])
        return bool(self.scene.segment_free(np.array([p0], dtype=float), np.array([p1], dtype=float))[0])

    def segment_free(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        """Whether the 2-D segment ``(x0, y0) -> (x1, y1)`` is free (exact)."""
        if self.scene.map is None and self._native is not None:
            return bool(self._native.segment_free_one((x0, y0), (x1, y1)))
        # The box is convex: the segment is inside iff both ends are (this
        # also rejects NaN).
        if not (
            self._x_lo <= x0 <= self._x_hi
            and self._x_lo <= x1 <= self._x_hi
            and self._y_lo <= y0 <= self._y_hi
            and self._y_lo <= y1 <= self._y_hi
        ):
            return False
        dx = x1 - x0
        dy = y1 - y0
        for cx, cy, e11, e12, e22 in self._coeffs_near(x0, y0, x1, y1):
            rx = x0 - cx
            ry = y0 - cy
            # h(s) = quad s^2 + 2 lin s + h(0) along the segment.
            quad = e11 * dx * dx + 2.0 * e12 * dx * dy + e22 * dy * dy
            lin = e11 * rx * dx + e12 * (rx * dy + ry * dx) + e22 * ry * dy
            s = -lin / quad if quad > 0.0 else 0.0
            s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
            # Evaluated at the point itself, as the barrier is, rather than
            # through the quadratic's coefficients.
            px = rx + s * dx
            py = ry + s * dy
            if e11 * px * px + 2.0 * e12 * px * py + e22 * py * py - 1.0 <= 0.0:
                return False
            if s < 1.0:
                # The end point is checked as well, as Scene.segment_free
                # does: when s is just below 1 the two values may differ in
                # the last bit.
                px = rx + dx
                py = ry + dy
                if e11 * px * px + 2.0 * e12 * px * py + e22 * py * py - 1.0 <= 0.0:
                    return False
        return True

    def checkMotion(self, s1: Any, s2: Any, *rest: Any) -> bool:  # noqa: N802 - OMPL's name
        """Whether the straight motion ``s1 -> s2`` is valid (and valid for the installed checker)."""
        try:
            if not self._limits_ok(s2):
                return False
            if not self.segment_free_between(self._position(s1), self._position(s2)):
                return False
            owner = self._si_ref() if self._si_ref is not None else None
            if owner is None:
                return True
            checker = owner.si.getStateValidityChecker()
            if checker is self._own_checker or self._is_own(checker):
                return True
            return self._installed_checker_motion(owner.si, s1, s2)
        except Exception as e:  # noqa: BLE001 - nothing may escape into OMPL
            self._log("ExactMotionValidator.checkMotion", e)
            return False

    def watch_checker(self, owner: SpaceInformationRef) -> None:
        """Honour the validity checker installed on ``owner.si`` (held weakly; the setup keeps ``owner``)."""
        self._si_ref = weakref.ref(owner)

    def _is_own(self, checker: Any) -> bool:
        """Whether ``checker`` is a scene checker of this validator's free space and robot (remembered)."""
        own = (
            isinstance(checker, SceneValidityChecker)
            and same_robot(checker.robot, self.robot)
            and same_free_space(checker.scene, self.scene)
        )
        if own:
            self._own_checker = checker
        return own

    def _installed_checker_motion(self, si: Any, s1: Any, s2: Any) -> bool:
        """OMPL's discrete motion check with the installed checker: ``s2``, then interpolated states."""
        if not si.isValid(s2):
            return False
        space = si.getStateSpace()
        n = int(space.validSegmentCount(s1, s2))
        if n < 2:
            return True
        if self._scratch is None:
            self._scratch = si.allocState()
        scratch = self._scratch
        for k in range(1, n):
            space.interpolate(s1, s2, k / n, scratch)
            if not si.isValid(scratch):
                return False
        return True
