"""The scene's state validity checker as an OMPL object that says whose it is.

OMPL gives a space information's validity checker back as an opaque C++
``ob.StateValidityChecker`` when it was installed as a Python function, so
nothing can tell later whether the checker a setup holds is still the one
built from a scene. :class:`SceneValidityChecker` is a Python
``ob.StateValidityChecker`` subclass: ``si.getStateValidityChecker()``
returns this very object (checked on the OMPL 2.0.1 wheel), with its
``scene`` and ``robot``. That is how

* :class:`~cbf_ompl.ompl_edge.motion_validator.ExactMotionValidator` knows
  whether the installed checker is the one its closed-form test already
  implies (:func:`scene_checker_of`), and checks every state with
  ``si.isValid`` otherwise;
* :class:`~cbf_ompl.planning.planner.CBFRRTstar` refuses a scene whose free
  space is not that of the setup's checker, and skips the second check of
  its reported states when the checker is its scene's.
"""

from __future__ import annotations

from typing import Any

from ompl import base as ob

from ..geometry.scene import Scene
from ..robots import Robot

__all__ = [
    "SceneValidityChecker",
    "SpaceInformationRef",
    "same_free_space",
    "same_robot",
    "scene_checker_of",
]


class SceneValidityChecker(ob.StateValidityChecker):
    """:meth:`Scene.validity_checker <cbf_ompl.geometry.scene.Scene.validity_checker>` as an OMPL checker.

    A state is valid when the robot's own limits hold and its reference
    point is free (bounds inclusive, every inflated obstacle strictly
    outside, the grid clear on a map scene).

    Parameters
    ----------
    si
        The space information it is installed on.
    scene, robot
        Whose free space and state layout it checks.

    Notes
    -----
    The class must not define ``__call__``: nanobind would then convert it
    to the ``std::function`` overload of ``setStateValidityChecker``, and
    OMPL would hand back an anonymous C++ checker (checked on the 2.0.1
    wheel). Call :meth:`isValid` (or ``si.isValid``) instead.
    """

    def __init__(self, si: Any, scene: Scene, robot: Robot) -> None:
        super().__init__(si)
        self.scene = scene
        self.robot = robot
        self._fn = scene.validity_checker(robot)

    def isValid(self, state: Any) -> bool:  # noqa: N802 - OMPL's name
        """Whether ``state`` is valid (see the class docstring)."""
        return self._fn(state)


class SpaceInformationRef:
    """A space information held for an object that the space information itself holds.

    A Python motion validator that kept ``si`` would form a reference cycle
    through C++ (``si`` holds the validator), which Python's collector
    cannot see: every setup would then live until exit, and nanobind
    reports the leak then. The setup owns this object (in its
    :class:`~cbf_ompl.ompl_edge.setups.SetupParts`) and the validator holds
    it by a weak reference, so ``si`` lives as long as the setup does.
    """

    __slots__ = ("__weakref__", "si")

    def __init__(self, si: Any) -> None:
        self.si = si


def scene_checker_of(si: Any) -> SceneValidityChecker | None:
    """The :class:`SceneValidityChecker` installed on ``si``, or None when its checker is another one."""
    checker = si.getStateValidityChecker()
    return checker if isinstance(checker, SceneValidityChecker) else None


def same_free_space(a: Scene, b: Scene) -> bool:
    """Whether two scenes have the same free space: bounds, obstacles, robot radius, inflation and map.

    Start, goal and name may differ (the planner takes start and goal from
    the problem definition).
    """
    if a is b:
        return True
    return bool(
        a.bounds == b.bounds
        and a.robot_radius == b.robot_radius
        and a.inflation == b.inflation
        and a.obstacles == b.obstacles
        and (a.map is b.map or (a.map is not None and b.map is not None and a.map == b.map))
    )


def same_robot(a: Robot, b: Robot) -> bool:
    """Whether two robot models are the same model with the same parameters (their limits decide validity)."""
    return a is b or (type(a) is type(b) and a.params() == b.params())
