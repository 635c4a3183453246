r"""Ready-made OMPL ``SimpleSetup`` objects for a scene and a robot.

:func:`make_control_setup` builds an ``oc.SimpleSetup`` whose state
propagator is a :class:`~cbf_ompl.ompl_edge.propagator.CbfQpPropagator` (CBF-QP
filtered, or plain); :func:`make_geometric_setup` builds an
``og.SimpleSetup`` for geometric baselines on the same state space, with the
same validity checker, start, goal and objective.

Both share these pieces:

- **State space** from :meth:`~cbf_ompl.robots.Robot.make_state_space`. For
  ``ob.SE2StateSpace`` (the unicycle) the weight of the yaw subspace is set
  to 0, so that OMPL's distance, and with it ``PathGeometric.length()`` and
  the path-length objective, is the Euclidean distance of the reference
  point (the paper's path length). ``ob.RealVectorStateSpace`` has no
  subspace weights: for the double integrator the OMPL distance also
  counts the velocity components.
- **Validity checker** :meth:`~cbf_ompl.geometry.scene.Scene.validity_checker`.
- **Motion validator** :class:`ExactMotionValidator`: the straight segment
  between the reference points of two states is tested in closed form
  against every inflated ellipse (no sampling, no tolerance) and the robot's
  limits at the end state. The validity-checking resolution is set fine as
  well, in case a caller replaces the validator.
- **Goal**: the scene's goal is a disc in *position*. Where OMPL's distance
  is the position distance (single integrator; unicycle with yaw weight 0)
  a C++ ``ob.GoalState`` with threshold ``goal_radius`` is exactly that
  disc and is used (:func:`make_goal`). For the double integrator a
  ``GoalState`` would threshold position *and* velocity, so the Python
  :class:`PositionDiscGoal` is used instead; with it, PRM-family planners
  (``og.PRM``, ``og.PRMstar``, whose helper thread checks the goal)
  deadlock on the OMPL 2.0.1 wheel: use RRT-family, KPIECE or BIT* planners.
- **Objective** ``ob.PathLengthOptimizationObjective``.

OMPL keeps raw pointers or nanobind handles to several of these Python
objects; every one is stored on the returned setup, see :func:`setup_parts`.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import control as oc
from ompl import geometric as og
from ompl import util as ou

from ..steering import SteeringSettings
from ..exceptions import ParameterError
from .propagator import CbfQpPropagator
from ..robots import Robot
from ..geometry.scene import Scene

__all__ = [
    "ExactMotionValidator",
    "PositionDiscGoal",
    "SetupParts",
    "VALIDITY_RESOLUTION",
    "has_position_metric",
    "make_control_setup",
    "make_geometric_setup",
    "make_goal",
    "make_state_space",
    "seed_ompl",
    "setup_parts",
]

log = logging.getLogger(__name__)

#: State validity checking resolution, as a fraction of the space's maximum
#: extent (OMPL's default is 0.01). Only used by OMPL's discrete motion
#: validator, which :class:`ExactMotionValidator` replaces.
VALIDITY_RESOLUTION = 0.002

# Attribute of the SimpleSetup that holds the SetupParts.
_PARTS_ATTR = "_cbf_ompl_refs"
# maxSampleCount of PositionDiscGoal. Planners that draw goal states through
# PlannerInputStates stop at this many per solve; BIT* draws them all up
# front (with 2**31 - 1 it never got past that loop), and its heuristics
# scan every goal vertex, so the count stays small.
_MAX_GOAL_SAMPLES = 100
# Rejection-sampling attempts for a free goal position before settling for a
# non-free one (check_problem guarantees that the disc has a free point).
_GOAL_SAMPLE_TRIES = 200
# Index of the SO(2) subspace inside ob.SE2StateSpace.
_SE2_YAW_SUBSPACE = 1


@dataclasses.dataclass(frozen=True)
class SetupParts:
    """The Python objects behind a setup, kept alive with it.

    Attributes
    ----------
    scene, robot
        What the setup was built from.
    state_space, control_space
        OMPL spaces (``control_space`` is None for a geometric setup).
    validity_checker
        The state validity function.
    motion_validator
        The :class:`ExactMotionValidator`.
    goal
        The goal (see :func:`make_goal`): ``ob.GoalState`` or :class:`PositionDiscGoal`.
    start
        The OMPL start state (``si.allocState()``).
    objective
        The path-length objective.
    propagator
        The :class:`~cbf_ompl.ompl_edge.propagator.CbfQpPropagator` (None for a
        geometric setup).
    """

    scene: Scene
    robot: Robot
    state_space: Any
    control_space: Any
    validity_checker: Callable[[Any], bool]
    motion_validator: ExactMotionValidator
    goal: Any
    start: Any
    objective: Any
    propagator: CbfQpPropagator | None


def setup_parts(setup: Any) -> SetupParts:
    """The :class:`SetupParts` of a setup built by this module.

    Raises
    ------
    ParameterError
        If ``setup`` was not built by :func:`make_control_setup` or
        :func:`make_geometric_setup`.
    """
    parts = getattr(setup, _PARTS_ATTR, None)
    if not isinstance(parts, SetupParts):
        raise ParameterError("setup", type(setup).__name__, "not built by cbf_ompl.ompl_edge.setups")
    return parts


def seed_ompl(seed: int) -> None:
    """Seed OMPL's random numbers (``ou.RNG.setSeed``) for the objects created next.

    Every ``ou.RNG`` created after the call (planners, samplers, the goal of
    this module) draws a reproducible seed. OMPL logs an error, "Random
    number generation already started", whenever some RNG already exists;
    for the instances created afterwards that message is wrong (checked on
    the 2.0.1 wheel), so it is silenced here.

    Parameters
    ----------
    seed
        Positive integer (OMPL ignores 0).

    Raises
    ------
    ParameterError
        If ``seed`` is not a positive integer below 2**32.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 < seed < 2**32:
        raise ParameterError("seed", seed, "must be an integer in [1, 2**32)")
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed))
    finally:
        ou.setLogLevel(level)


class _OnceLogger:
    """Logs an error once per (place, exception type); callbacks run 1e4+ times."""

    def __init__(self) -> None:
        self._seen: set[tuple[str, str]] = set()

    def __call__(self, where: str, error: Exception) -> None:
        key = (where, type(error).__qualname__)
        if key not in self._seen:
            self._seen.add(key)
            log.error("%s failed (%s: %s); further such errors are not logged", where, key[1], error, exc_info=error)


# ---------------------------------------------------------------- goal


class PositionDiscGoal(ob.GoalSampleableRegion):
    """The scene's goal: the closed disc of ``goal_radius`` around ``goal``, in position.

    ``distanceGoal`` is the reference point's distance to the disc centre
    and the threshold is the radius, so ``isSatisfied`` holds exactly on
    the disc whatever the yaw or velocity. ``sampleGoal`` draws the other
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
        self._cx, self._cy = float(scene.goal[0]), float(scene.goal[1])
        self._radius = float(scene.goal_radius)
        self.setThreshold(self._radius)
        self._xy = robot.xy_from_ompl
        self._is_free_xy = scene.is_free_xy
        self._sampler = si.allocStateSampler()
        self._rng = ou.RNG()
        self._log = _OnceLogger()

    def distanceGoal(self, state: Any) -> float:  # noqa: N802 - OMPL's name
        """Distance of the state's reference point to the goal centre [m]."""
        try:
            x, y = self._xy(state)
            dx = x - self._cx
            dy = y - self._cy
            return math.sqrt(dx * dx + dy * dy)
        except Exception as e:  # noqa: BLE001 - nothing may escape into OMPL
            self._log("PositionDiscGoal.distanceGoal", e)
            return math.inf

    def sample_position(self) -> tuple[float, float]:
        """A uniform position in the disc, free if one was found in a few tries."""
        rng = self._rng
        x, y = self._cx, self._cy
        for _ in range(_GOAL_SAMPLE_TRIES):
            r = self._radius * math.sqrt(rng.uniform01())
            t = rng.uniformReal(-math.pi, math.pi)
            x = self._cx + r * math.cos(t)
            y = self._cy + r * math.sin(t)
            if self._is_free_xy(x, y):
                break
        return x, y

    def sampleGoal(self, state: Any) -> None:  # noqa: N802 - OMPL's name
        """Write a random goal state into ``state``."""
        try:
            self._sampler.sampleUniform(state)
            q = self.robot.state_from_ompl(state)
            q[0], q[1] = self.sample_position()
            self.robot.state_to_ompl(q, state)
        except Exception as e:  # noqa: BLE001
            self._log("PositionDiscGoal.sampleGoal", e)
            try:
                q = np.zeros(self.robot.state_dim)
                q[0], q[1] = self._cx, self._cy
                self.robot.state_to_ompl(q, state)
            except Exception:  # noqa: BLE001, S110 - already logged above
                pass

    def maxSampleCount(self) -> int:  # noqa: N802 - OMPL's name
        """At most 100 goal states per solve through ``PlannerInputStates`` (goal bias is not limited)."""
        return _MAX_GOAL_SAMPLES


# ---------------------------------------------------------------- motions


class ExactMotionValidator(ob.MotionValidator):
    """Closed-form straight-segment check of the reference point.

    ``checkMotion(s1, s2)`` holds when the robot's limits hold at ``s2``
    and the whole segment between the reference points of ``s1`` and
    ``s2`` lies in the bounds (inclusive) and strictly outside every
    inflated ellipse. ``s1`` is assumed valid, as OMPL's own validators do.

    The segment test is the exact minimum of each ellipse barrier along the
    segment (a convex quadratic in the segment parameter), in plain Python
    floats: more than ten times faster (about 4 µs) than the batched
    :meth:`~cbf_ompl.geometry.scene.Scene.segment_free` for one segment, and equal
    to it up to rounding.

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
        self.scene = scene
        self.robot = robot
        self._xy = robot.xy_from_ompl
        self._limits_ok = robot.state_limits_ok_ompl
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
        self._log = _OnceLogger()

    def _coeffs_near(self, x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float, float, float, float]]:
        if self._map is None:
            return self._coeffs
        box = (min(x0, x1), max(x0, x1), min(y0, y1), max(y0, y1))
        return [self._coeffs[k] for k in self._map.barrier_indices_near(self._n_obstacles, box)]

    def segment_free(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        """Whether the segment ``(x0, y0) -> (x1, y1)`` is free (exact)."""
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
        """Whether the straight motion ``s1 -> s2`` is valid."""
        try:
            if not self._limits_ok(s2):
                return False
            x0, y0 = self._xy(s1)
            x1, y1 = self._xy(s2)
            return self.segment_free(x0, y0, x1, y1)
        except Exception as e:  # noqa: BLE001 - nothing may escape into OMPL
            self._log("ExactMotionValidator.checkMotion", e)
            return False


# ---------------------------------------------------------------- setups


def make_state_space(scene: Scene, robot: Robot) -> Any:
    """The robot's OMPL state space over the scene's bounds.

    For ``ob.SE2StateSpace`` the yaw subspace weight is set to 0, so that
    OMPL distances are reference-point distances.
    """
    space = robot.make_state_space(np.asarray(scene.bounds, dtype=float))
    if isinstance(space, ob.SE2StateSpace):
        space.setSubspaceWeight(_SE2_YAW_SUBSPACE, 0.0)
    return space


def has_position_metric(space: Any) -> bool:
    """Whether OMPL's distance on ``space`` is the reference point's Euclidean distance.

    True for ``ob.RealVectorStateSpace(2)`` and for ``ob.SE2StateSpace``
    with weights (1, 0), as :func:`make_state_space` sets them.
    """
    if isinstance(space, ob.SE2StateSpace):
        weights = space.getSubspaceWeights()
        return bool(weights[0] == 1.0 and weights[_SE2_YAW_SUBSPACE] == 0.0)
    if isinstance(space, ob.RealVectorStateSpace):
        return bool(space.getDimension() == 2)
    return False


def make_goal(si: Any, scene: Scene, robot: Robot, space: Any) -> Any:
    """The scene's goal disc as an OMPL goal.

    Where OMPL's distance is the position distance (:func:`has_position_metric`),
    a C++ ``ob.GoalState`` at the disc centre (other components 0) with
    threshold ``goal_radius`` is exactly the disc, and it is used: a Python
    goal cannot be used by planners whose helper thread checks goals (PRM,
    PRM*: the process deadlocks on the GIL). Otherwise (the double
    integrator, whose distance includes the velocity) a
    :class:`PositionDiscGoal`.
    """
    if has_position_metric(space):
        q = np.zeros(robot.state_dim)
        q[:2] = scene.goal
        state = si.allocState()
        robot.state_to_ompl(q, state)
        goal = ob.GoalState(si)
        goal.setState(state)
        goal.setThreshold(float(scene.goal_radius))
        return goal
    return PositionDiscGoal(si, scene, robot)


def _configure(setup: Any, si: Any, scene: Scene, robot: Robot, space: Any) -> dict[str, Any]:
    """Checker, motion validator, start, goal and objective shared by both setups."""
    checker = scene.validity_checker(robot)
    setup.setStateValidityChecker(checker)
    motion_validator = ExactMotionValidator(si, scene, robot)
    si.setMotionValidator(motion_validator)
    si.setStateValidityCheckingResolution(VALIDITY_RESOLUTION)
    start = si.allocState()
    robot.state_to_ompl(scene.start_state(robot.state_dim), start)
    setup.setStartState(start)
    goal = make_goal(si, scene, robot, space)
    setup.setGoal(goal)
    objective = ob.PathLengthOptimizationObjective(si)
    setup.setOptimizationObjective(objective)
    return {
        "validity_checker": checker,
        "motion_validator": motion_validator,
        "goal": goal,
        "start": start,
        "objective": objective,
    }


def make_control_setup(
    scene: Scene,
    robot: Robot,
    *,
    cbf: bool = True,
    min_steps: int = 1,
    max_steps: int = 20,
    settings: SteeringSettings | None = None,
    **overrides: Any,
) -> oc.SimpleSetup:
    """An ``oc.SimpleSetup`` for ``robot`` in ``scene`` with a CBF-QP (or plain) propagator.

    Parameters
    ----------
    scene, robot
        The problem.
    cbf
        True (default): :class:`~cbf_ompl.ompl_edge.propagator.CbfQpPropagator` with
        the filter (CBF-RRT when used with ``oc.RRT``); False: the plain
        propagator, collisions left to the validity checker.
    min_steps, max_steps
        Control duration range in propagation steps; defaults 1 and 20.
    settings
        The propagator's :class:`~cbf_ompl.steering.SteeringSettings`
        (default: the defaults); its ``dt`` is also the propagation step size.
    **overrides
        Fields of ``settings`` to replace, e.g. ``dt=0.1``.

    Returns
    -------
    oc.SimpleSetup
        With state space, control space, validity checker, exact motion
        validator, propagator, start, :class:`PositionDiscGoal` and the
        path-length objective set; no planner. :func:`setup_parts` returns
        its Python parts (the propagator's counters among them).

    Raises
    ------
    SceneError
        If the scene poses no well-formed problem for the robot
        (:meth:`~cbf_ompl.geometry.scene.Scene.check_problem`).
    ParameterError
        For an invalid ``min_steps`` or ``max_steps``, or settings out of
        range or not suited to the robot.
    BackendError
        If the QP backend is not available.
    """
    scene.check_problem(robot.state_dim)
    for field, value in (("min_steps", min_steps), ("max_steps", max_steps)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ParameterError(field, value, "must be a positive integer")
    if min_steps > max_steps:
        raise ParameterError("min_steps", min_steps, f"must be <= max_steps = {max_steps}")
    space = make_state_space(scene, robot)
    propagator = CbfQpPropagator(scene, robot, settings=settings, cbf=cbf, state_space=space, **overrides)
    cspace = robot.make_control_space(space)
    setup = oc.SimpleSetup(cspace)
    si = setup.getSpaceInformation()
    setup.setStatePropagator(propagator)
    si.setPropagationStepSize(propagator.dt)
    si.setMinMaxControlDuration(int(min_steps), int(max_steps))
    shared = _configure(setup, si, scene, robot, space)
    parts = SetupParts(
        scene=scene, robot=robot, state_space=space, control_space=cspace, propagator=propagator, **shared
    )
    setattr(setup, _PARTS_ATTR, parts)
    return setup


def make_geometric_setup(scene: Scene, robot: Robot) -> og.SimpleSetup:
    """An ``og.SimpleSetup`` on the same space, checker, start, goal and objective.

    Parameters
    ----------
    scene, robot
        The problem. Geometric planners ignore the robot's dynamics: this is
        for baselines.

    Returns
    -------
    og.SimpleSetup
        A :class:`cbf_ompl.ompl_edge.simplify.GeometricSetup` (an ``og.SimpleSetup``
        whose ``simplifySolution`` keeps our planners' paths drivable). No
        planner set; motions are checked by :class:`ExactMotionValidator`.

    Raises
    ------
    SceneError
        If the scene poses no well-formed problem for the robot.
    """
    scene.check_problem(robot.state_dim)
    from .simplify import GeometricSetup

    space = make_state_space(scene, robot)
    # og.SimpleSetup whose simplifySolution keeps our planners' paths drivable.
    setup = GeometricSetup(space)
    si = setup.getSpaceInformation()
    shared = _configure(setup, si, scene, robot, space)
    parts = SetupParts(scene=scene, robot=robot, state_space=space, control_space=None, propagator=None, **shared)
    setattr(setup, _PARTS_ATTR, parts)
    return setup
