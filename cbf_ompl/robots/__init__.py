"""Robots: control-affine dynamics, input bounds, open-loop plans, CLFs and OMPL conversions."""

from __future__ import annotations

from typing import Any

from ..exceptions import ParameterError
from .base import OpenLoopPlan, Robot
from .double_integrator import DoubleIntegrator
from .single_integrator import SingleIntegrator
from .unicycle import Unicycle

__all__ = [
    "DoubleIntegrator",
    "OpenLoopPlan",
    "ROBOTS",
    "Robot",
    "SingleIntegrator",
    "Unicycle",
    "make_robot",
    "robot_names",
]

#: Registry of robot names to classes.
ROBOTS: dict[str, type[Robot]] = {
    cls.name: cls for cls in (DoubleIntegrator, SingleIntegrator, Unicycle)
}


def robot_names() -> list[str]:
    """Sorted names accepted by :func:`make_robot`."""
    return sorted(ROBOTS)


def make_robot(name: str, **params: Any) -> Robot:
    """Build a robot by registry name.

    Parameters
    ----------
    name
        ``"unicycle"``, ``"single-integrator"`` or ``"double-integrator"``.
    **params
        Keyword parameters of the robot class (see each class for units).

    Raises
    ------
    ParameterError
        For an unknown name, an unknown parameter or an invalid value.
    """
    try:
        cls = ROBOTS[name]
    except (KeyError, TypeError):
        raise ParameterError("robot", name, f"unknown robot; choose one of {', '.join(robot_names())}") from None
    try:
        return cls(**params)
    except TypeError as e:
        known = ", ".join(cls().params()) if params else ""
        bad = next(iter(params), "?")
        raise ParameterError(f"{name}.{bad}", params.get(bad), f"unknown parameter; known: {known}") from e
