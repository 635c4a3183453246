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
  point (the paper's path length). The double integrator's space is a
  compound of position and velocity with velocity weight 0, for the same
  reason (:meth:`~cbf_ompl.robots.DoubleIntegrator.make_state_space`).
- **Validity checker** :class:`~cbf_ompl.ompl_edge.validity.SceneValidityChecker`
  (:meth:`~cbf_ompl.geometry.scene.Scene.validity_checker` as an OMPL object
  that names its scene).
- **Motion validator** :class:`ExactMotionValidator`: the straight segment
  between the reference points of two states is tested in closed form
  against every inflated ellipse (no sampling, no tolerance) and the robot's
  limits at the end state. The validity-checking resolution is set fine as
  well, in case a caller replaces the validator.
- **Goal**: the scene's goal is a disc in *position*. Where OMPL's distance
  is the position distance (every robot's space as built here) a C++
  ``ob.GoalState`` with threshold ``goal_radius`` is exactly that disc and
  is used (:func:`make_goal`). On a space whose distance is not that, the
  Python :class:`PositionDiscGoal` is used instead; with it, PRM-family
  planners (``og.PRM``, ``og.PRMstar``, whose helper thread checks the
  goal) deadlock on the OMPL 2.0.1 wheel: use RRT-family, KPIECE or BIT*
  planners.
- **Objective** ``ob.PathLengthOptimizationObjective``.

On a moving scene both setups are in space-time (``ob.SpaceTimeStateSpace``
with the checker, goal and start of :mod:`cbf_ompl.ompl_edge.spacetime_checks`;
docs/moving-ompl.md).

OMPL keeps raw pointers or nanobind handles to several of these Python
objects; every one is stored on the returned setup, see :func:`setup_parts`.
"""

from __future__ import annotations

import dataclasses
import logging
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
from ..planning.reference_point import with_position
from . import spacetime, spacetime_checks
from .goal import PositionDiscGoal
from .motion_validator import ExactMotionValidator
from .simplify import GeometricSetup
from .validity import SceneValidityChecker, SpaceInformationRef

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
        The :class:`~cbf_ompl.ompl_edge.validity.SceneValidityChecker` (``isValid(state)``).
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
    si_ref
        The :class:`~cbf_ompl.ompl_edge.validity.SpaceInformationRef` through
        which the motion validator sees the installed validity checker.
    horizon
        For a space-time setup (:func:`make_geometric_setup` or
        :func:`make_control_setup` on a moving scene): the upper time bound
        [s]; None otherwise. Its
        ``validity_checker``, ``motion_validator`` and ``goal`` are then the
        :mod:`cbf_ompl.ompl_edge.spacetime` ones.
    """

    scene: Scene
    robot: Robot
    state_space: Any
    control_space: Any
    validity_checker: SceneValidityChecker
    motion_validator: ExactMotionValidator
    goal: Any
    start: Any
    objective: Any
    propagator: CbfQpPropagator | None
    si_ref: SpaceInformationRef | None = None
    #: The time horizon [s] of a space-time setup (None for the robot's own space).
    horizon: float | None = None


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


def make_state_space(scene: Scene, robot: Robot) -> Any:
    """The robot's OMPL state space over the scene's bounds.

    For ``ob.SE2StateSpace`` the yaw subspace weight is set to 0, so that
    OMPL distances are reference-point distances (the unicycle's own
    :meth:`~cbf_ompl.robots.Unicycle.make_state_space` already has it; a
    robot of one's own returning OMPL's default weights gets it here).
    """
    space = robot.make_state_space(np.asarray(scene.bounds, dtype=float))
    if isinstance(space, ob.SE2StateSpace):
        space.setSubspaceWeight(_SE2_YAW_SUBSPACE, 0.0)
    return space


def has_position_metric(space: Any, dim: int = 2) -> bool:
    """Whether OMPL's distance on ``space`` is the reference point's Euclidean distance.

    True for ``ob.RealVectorStateSpace(dim)``, for ``ob.SE2StateSpace`` with
    weights (1, 0) in 2-D, as :func:`make_state_space` sets them, and for an
    ``ob.CompoundStateSpace`` whose first subspace is a
    ``RealVectorStateSpace(dim)`` of weight 1 and whose other subspaces have
    weight 0 (the double integrator's, and the 3-D unicycle's R^3 x SO(2)).
    ``dim`` is the workspace dimension (``robot.workspace_dim``).
    """
    if isinstance(space, ob.SE2StateSpace):
        weights = space.getSubspaceWeights()
        return bool(dim == 2 and weights[0] == 1.0 and weights[_SE2_YAW_SUBSPACE] == 0.0)
    if isinstance(space, ob.RealVectorStateSpace):
        return bool(space.getDimension() == dim)
    if isinstance(space, ob.CompoundStateSpace) and space.getSubspaceCount() >= 1:
        first = space.getSubspace(0)
        weights = list(space.getSubspaceWeights())
        return bool(
            isinstance(first, ob.RealVectorStateSpace)
            and first.getDimension() == dim
            and weights[0] == 1.0
            and all(w == 0.0 for w in weights[1:])
        )
    return False


def make_goal(si: Any, scene: Scene, robot: Robot, space: Any) -> Any:
    """The scene's goal disc as an OMPL goal.

    Where OMPL's distance is the position distance (:func:`has_position_metric`),
    a C++ ``ob.GoalState`` at the disc centre (other components 0) with
    threshold ``goal_radius`` is exactly the disc, and it is used: a Python
    goal cannot be used by planners whose helper thread checks goals (PRM,
    PRM*: the process deadlocks on the GIL). Otherwise (a user's space whose
    distance counts more than the position) a :class:`PositionDiscGoal`.
    """
    if has_position_metric(space, robot.workspace_dim):
        q = with_position(robot, np.zeros(robot.state_dim), scene.goal)
        state = si.allocState()
        robot.state_to_ompl(q, state)
        goal = ob.GoalState(si)
        goal.setState(state)
        goal.setThreshold(float(scene.goal_radius))
        return goal
    return PositionDiscGoal(si, scene, robot)


def _configure(setup: Any, si: Any, scene: Scene, robot: Robot, space: Any) -> dict[str, Any]:
    """Checker, motion validator, start, goal and objective shared by both setups."""
    # An OMPL object that names its scene, so that the motion validator and
    # our planners can tell whether a later checker is still this one.
    checker = SceneValidityChecker(si, scene, robot)
    setup.setStateValidityChecker(checker)
    motion_validator = ExactMotionValidator(si, scene, robot)
    # The validator honours a checker installed later; it sees si through this, owned by the setup.
    si_ref = SpaceInformationRef(si)
    motion_validator.watch_checker(si_ref)
    si.setMotionValidator(motion_validator)
    si.setStateValidityCheckingResolution(VALIDITY_RESOLUTION)
    start = si.allocState()
    robot.state_to_ompl(scene.start_state(robot.state_dim), start)
    return _start_goal_objective(setup, si, start, make_goal(si, scene, robot, space), checker, motion_validator, si_ref)


def _start_goal_objective(
    setup: Any, si: Any, start: Any, goal: Any, checker: Any, motion_validator: Any, si_ref: Any
) -> dict[str, Any]:
    """Set the start, the goal and the path-length objective; the Python parts both kinds of setup keep."""
    setup.setStartState(start)
    setup.setGoal(goal)
    objective = ob.PathLengthOptimizationObjective(si)
    setup.setOptimizationObjective(objective)
    return {
        "validity_checker": checker,
        "motion_validator": motion_validator,
        "goal": goal,
        "start": start,
        "objective": objective,
        "si_ref": si_ref,
    }


def make_control_setup(
    scene: Scene,
    robot: Robot,
    *,
    cbf: bool = True,
    min_steps: int = 1,
    max_steps: int = 20,
    settings: SteeringSettings | None = None,
    check: bool = True,
    horizon: float | None = None,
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
    check
        False when the caller has already checked the scene's problem for
        this robot (:meth:`~cbf_ompl.geometry.scene.Scene.check_problem`):
        it is then not checked again.
    horizon
        On a moving scene, the last time [s] of the space-time setup (None:
        :func:`~cbf_ompl.ompl_edge.spacetime.default_horizon`, as for
        :func:`make_geometric_setup`); refused on a static scene.
    **overrides
        Fields of ``settings`` to replace, e.g. ``dt=0.1``.

    On a moving scene the setup is in space-time (docs/moving-ompl.md,
    "Control setups"): its state space is ``ob.SpaceTimeStateSpace(robot
    space, vMax, 0)`` with time bounds ``[0, horizon]``, the control space
    the robot's, the propagator advances time (and makes a motion with a
    refused sub-step invalid, :mod:`cbf_ompl.ompl_edge.propagator`), states
    are valid at their time, the goal is the disc at any time and the start
    is at t = 0: the pieces of :func:`make_geometric_setup`'s space-time setup.

    Returns
    -------
    oc.SimpleSetup
        With state space, control space, validity checker, exact motion
        validator, propagator, start, goal (:func:`make_goal`) and the
        path-length objective set; no planner. :func:`setup_parts` returns
        its Python parts (the propagator's counters among them).

    Raises
    ------
    SceneError
        If the scene poses no well-formed problem for the robot
        (:meth:`~cbf_ompl.geometry.scene.Scene.check_problem`).
    ParameterError
        For an invalid ``min_steps`` or ``max_steps``, settings out of
        range or not suited to the robot, or a bad ``horizon``
        (:func:`~cbf_ompl.ompl_edge.spacetime.check_horizon`; any horizon on
        a static scene).
    BackendError
        If the QP backend is not available.
    """
    if not scene.is_moving and horizon is not None:
        raise ParameterError("horizon", horizon, "applies to moving scenes (a space-time setup) only")
    if check:
        scene.check_problem(robot.state_dim, robot)
    for field, value in (("min_steps", min_steps), ("max_steps", max_steps)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ParameterError(field, value, "must be a positive integer")
    if min_steps > max_steps:
        raise ParameterError("min_steps", min_steps, f"must be <= max_steps = {max_steps}")
    if scene.is_moving:
        horizon = spacetime.check_horizon(horizon, scene, robot)
        space = spacetime.make_space_time_space(make_state_space(scene, robot), robot, horizon)
    else:
        space = make_state_space(scene, robot)
    propagator = CbfQpPropagator(scene, robot, settings=settings, cbf=cbf, state_space=space, **overrides)
    cspace = robot.make_control_space(space)
    setup = oc.SimpleSetup(cspace)
    si = setup.getSpaceInformation()
    setup.setStatePropagator(propagator)
    si.setPropagationStepSize(propagator.dt)
    si.setMinMaxControlDuration(int(min_steps), int(max_steps))
    if scene.is_moving:
        shared = _configure_space_time(setup, si, scene, robot, horizon)
    else:
        shared = _configure(setup, si, scene, robot, space)
    parts = SetupParts(
        scene=scene, robot=robot, state_space=space, control_space=cspace, propagator=propagator,
        horizon=horizon, **shared,
    )
    setattr(setup, _PARTS_ATTR, parts)
    return setup


def make_geometric_setup(
    scene: Scene,
    robot: Robot,
    *,
    check: bool = True,
    horizon: float | None = None,
    space_time: bool | None = None,
) -> og.SimpleSetup:
    """An ``og.SimpleSetup`` on the same space, checker, start, goal and objective.

    On a moving scene the setup is in space-time
    (:mod:`cbf_ompl.ompl_edge.spacetime`): its space is
    ``ob.SpaceTimeStateSpace(robot_space, vMax)``, states are valid at their
    time, motions go forward in time within the robot's speed limit and are
    free at their times, and the goal is the disc at any time in ``[0, horizon]``.

    Parameters
    ----------
    scene, robot
        The problem. Geometric planners ignore the robot's dynamics: this is
        for baselines.
    check
        False when the caller has already checked the scene's problem for
        this robot: it is then not checked again.
    horizon
        The space-time setup's last time [s] (default
        :func:`~cbf_ompl.ompl_edge.spacetime.default_horizon`); refused for a
        setup in the robot's own space.
    space_time
        Build the space-time setup (default: exactly when the scene moves).
        A static scene in space-time is the same problem with time added; a
        moving scene in the robot's own space is refused.

    Returns
    -------
    og.SimpleSetup
        A :class:`cbf_ompl.ompl_edge.simplify.GeometricSetup` (an ``og.SimpleSetup``
        whose ``simplifySolution`` keeps our planners' paths drivable). No
        planner set; motions are checked by :class:`ExactMotionValidator`
        (space-time: :class:`~cbf_ompl.ompl_edge.spacetime_checks.SpaceTimeMotionValidator`).

    Raises
    ------
    SceneError
        If the scene poses no well-formed problem for the robot, or moves
        and ``space_time`` is False.
    ParameterError
        For a bad ``horizon`` (:func:`~cbf_ompl.ompl_edge.spacetime.check_horizon`),
        or a horizon without space-time.
    """
    if space_time is None:
        space_time = scene.is_moving
    if not space_time:
        scene.require_static("a geometric setup without time (space_time=False)")
        if horizon is not None:
            raise ParameterError("horizon", horizon, "applies to moving scenes (a space-time setup) only")
    if check:
        scene.check_problem(robot.state_dim, robot)
    if space_time:
        return _space_time_setup(scene, robot, horizon)
    space = make_state_space(scene, robot)
    # og.SimpleSetup whose simplifySolution keeps our planners' paths drivable.
    setup = GeometricSetup(space)
    si = setup.getSpaceInformation()
    shared = _configure(setup, si, scene, robot, space)
    parts = SetupParts(scene=scene, robot=robot, state_space=space, control_space=None, propagator=None, **shared)
    setattr(setup, _PARTS_ATTR, parts)
    return setup


def _space_time_setup(scene: Scene, robot: Robot, horizon: float | None) -> og.SimpleSetup:
    """The geometric setup in ``ob.SpaceTimeStateSpace`` (see :mod:`cbf_ompl.ompl_edge.spacetime`)."""
    horizon = spacetime.check_horizon(horizon, scene, robot)
    space = spacetime.make_space_time_space(make_state_space(scene, robot), robot, horizon)
    setup = GeometricSetup(space)
    si = setup.getSpaceInformation()
    shared = _configure_space_time(setup, si, scene, robot, horizon)
    parts = SetupParts(
        scene=scene, robot=robot, state_space=space, control_space=None, propagator=None, horizon=horizon, **shared
    )
    setattr(setup, _PARTS_ATTR, parts)
    return setup


def _configure_space_time(setup: Any, si: Any, scene: Scene, robot: Robot, horizon: float) -> dict[str, Any]:
    """Space-time checker, motion validator, start (t = 0), goal and objective, shared by both setups."""
    checker = spacetime_checks.SpaceTimeValidityChecker(si, scene, robot, horizon)
    setup.setStateValidityChecker(checker)
    motion_validator = spacetime_checks.SpaceTimeMotionValidator(si, scene, robot)
    si_ref = SpaceInformationRef(si)
    motion_validator.watch_checker(si_ref)
    si.setMotionValidator(motion_validator)
    si.setStateValidityCheckingResolution(VALIDITY_RESOLUTION)
    start = si.allocState()
    spacetime.write_state(robot, scene.start_state(robot.state_dim), 0.0, start)
    goal = spacetime_checks.SpaceTimeGoal(si, scene, robot, horizon)
    return _start_goal_objective(setup, si, start, goal, checker, motion_validator, si_ref)
