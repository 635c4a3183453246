"""Checks that a user's OMPL spaces fit the robot and the scene.

A planner or propagator plugged into a user's own ``SimpleSetup`` reads and
writes states through the robot's conversions (``state.getX()`` for the
unicycle, ``state[i]`` for the integrators). On a space of another type or
dimension those fail deep inside ``solve`` (an ``AttributeError`` logged as
a crash), and on other bounds the planner and OMPL disagree on the free
space. :func:`check_space_information` finds these at construction and
raises :class:`~cbf_ompl.exceptions.ParameterError` naming both sides:

* the state space's type and dimension against the robot's
  (:meth:`~cbf_ompl.robots.Robot.make_state_space`);
* its bounds against the scene's (position) and the robot's (e.g. the
  double integrator's velocity box): they must contain them (wider bounds
  only log a warning);
* for a control space: type, dimension and bounds against the robot's
  inputs (:meth:`~cbf_ompl.robots.Robot.make_control_space`).
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from ompl import base as ob

from ..exceptions import ParameterError
from ..robots import Robot
from ..geometry.scene import Scene

log = logging.getLogger(__name__)

__all__ = [
    "check_control_space",
    "check_space_information",
    "check_state_space",
    "describe_space",
    "space_real_bounds",
]

# Bounds agree when they differ by at most this fraction of their width
# (bounds computed by the user's own arithmetic may differ in the last bits).
_BOUNDS_RTOL = 1e-9


def describe_space(space: Any) -> str:
    """A short name of an OMPL space: ``"SE2StateSpace"``, ``"RealVectorStateSpace(2)"``, ..."""
    name = type(space).__name__
    if name.startswith("RealVector"):
        return f"{name}({int(space.getDimension())})"
    if name == "CompoundStateSpace":
        parts = ", ".join(describe_space(space.getSubspace(i)) for i in range(int(space.getSubspaceCount())))
        return f"{name}({parts})"
    return name


def space_real_bounds(space: Any) -> tuple[list[float], list[float]] | None:
    """``(low, high)`` of a space's real-vector components in state order, or None if it has none.

    ``getBounds()`` where the space has it (``RealVectorStateSpace``, SE2's
    position); for another compound space (the double integrator's position
    and velocity) the subspaces' bounds in order, skipping unbounded ones
    (``SO2``).
    """
    get = getattr(space, "getBounds", None)
    if get is not None:
        b = get()
        return list(b.low), list(b.high)
    count = getattr(space, "getSubspaceCount", None)
    if count is None:
        return None
    low: list[float] = []
    high: list[float] = []
    for i in range(int(count())):
        sub = space_real_bounds(space.getSubspace(i))
        if sub is not None:
            low += sub[0]
            high += sub[1]
    return (low, high) if low else None


_bounds = space_real_bounds
# Names of the position axes in messages.
_AXES = ("x", "y", "z")


def _check_bounds(field: str, got: Any, want: Any, labels: dict[int, str], owner: str) -> None:
    """Require the bounds of ``got`` to contain those of ``want`` on the components ``labels`` names.

    Narrower bounds are an error: the robot's motions (kept inside the
    scene's bounds and the robot's limits by the barriers, not by OMPL) would
    leave the space. Wider bounds only waste samples outside the scene, which
    the validity checker rejects: a log warning.
    """
    got_b, want_b = _bounds(got), _bounds(want)
    if got_b is None or want_b is None:
        return
    for i, label in labels.items():
        if i >= min(len(got_b[0]), len(want_b[0])):
            continue
        lo, hi = got_b[0][i], got_b[1][i]
        want_lo, want_hi = want_b[0][i], want_b[1][i]
        slack = _BOUNDS_RTOL * max(abs(want_hi - want_lo), 1.0)
        if not (lo <= want_lo + slack and hi >= want_hi - slack):
            reason = f"{label} bounds [{lo:g}, {hi:g}] do not contain the [{want_lo:g}, {want_hi:g}] of {owner}"
            raise ParameterError(field, describe_space(got), reason)
        if lo < want_lo - slack or hi > want_hi + slack:
            log.warning(
                "%s %s: %s bounds [%g, %g] are wider than the [%g, %g] of %s; states outside those are invalid",
                field, describe_space(got), label, lo, hi, want_lo, want_hi, owner,
            )


def check_state_space(space: Any, scene: Scene, robot: Robot) -> None:
    """Check an OMPL state space against the robot's state and the scene's bounds.

    Raises
    ------
    ParameterError
        On field ``"state_space"``: another space type or dimension than the
        robot's (e.g. "unicycle needs an SE2StateSpace, got
        RealVectorStateSpace(2)"), position bounds that do not contain the
        scene's, or bounds on the further state components that do not
        contain the robot's limits; a moving scene on a space that is not
        an ``ob.SpaceTimeStateSpace`` (its component 0 is checked as above).
    """
    if isinstance(space, ob.SpaceTimeStateSpace):
        space = space.getSpaceComponent()
    elif scene.is_moving and not isinstance(space, ob.SpaceTimeStateSpace):
        reason = "a scene with moving obstacles needs ob.SpaceTimeStateSpace(robot space, v_max) (make_geometric_setup builds it)"
        raise ParameterError("state_space", describe_space(space), reason)
    want = robot.make_state_space(np.asarray(scene.bounds, dtype=float))
    got_name, want_name = describe_space(space), describe_space(want)
    if got_name != want_name or int(space.getDimension()) != int(want.getDimension()):
        reason = f"{robot.name} needs an {want_name} (state of {robot.state_dim} components), got {got_name}"
        raise ParameterError("state_space", got_name, reason)
    dim = scene.dim
    axes = {i: _AXES[i] if i < len(_AXES) else f"position[{i}]" for i in range(dim)}
    _check_bounds("state_space", space, want, axes, f"scene {scene.name!r}")
    others = {i: f"state[{i}]" for i in range(dim, robot.state_dim)}
    _check_bounds("state_space", space, want, others, f"the {robot!r}")


def check_control_space(cspace: Any, robot: Robot, state_space: Any) -> None:
    """Check an OMPL control space against the robot's physical inputs.

    Raises
    ------
    ParameterError
        On field ``"control_space"`` for another type or dimension than
        :meth:`~cbf_ompl.robots.Robot.make_control_space` gives, or bounds
        that do not contain the robot's input box.
    """
    want = robot.make_control_space(state_space)
    got_name, want_name = describe_space(cspace), describe_space(want)
    if type(cspace) is not type(want) or int(cspace.getDimension()) != int(want.getDimension()):
        reason = f"{robot.name} needs a {want_name} (inputs of {robot.control_dim} components), got {got_name}"
        raise ParameterError("control_space", got_name, reason)
    labels = {i: f"input[{i}]" for i in range(robot.control_dim)}
    _check_bounds("control_space", cspace, want, labels, f"the {robot.name}'s input box")


def check_space_information(si: Any, scene: Scene, robot: Robot) -> None:
    """Check a space information's state space and, for a control one, its control space.

    Parameters
    ----------
    si
        ``ob.SpaceInformation`` or ``oc.SpaceInformation``.
    scene, robot
        What the planner or propagator was given.

    Raises
    ------
    ParameterError
        See :func:`check_state_space` and :func:`check_control_space`.
    """
    space = si.getStateSpace()
    check_state_space(space, scene, robot)
    get_cspace = getattr(si, "getControlSpace", None)
    if get_cspace is not None:
        check_control_space(get_cspace(), robot, space)
