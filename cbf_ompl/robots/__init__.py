"""Robots: control-affine dynamics, input bounds, open-loop plans, CLFs and OMPL conversions."""

from __future__ import annotations

import inspect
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
    # Unknown names are checked against the signature rather than by catching
    # TypeError, which would also hide a genuine bug inside a constructor.
    accepted = [
        p.name
        for p in inspect.signature(cls).parameters.values()
        if p.kind in (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    ]
    for key in params:
        if key not in accepted:
            raise ParameterError(f"{name}.{key}", params[key], f"unknown parameter; known: {', '.join(accepted)}")
    return cls(**params)
