"""Robots: control-affine dynamics, input bounds, open-loop plans, CLFs and OMPL conversions.

Every built-in robot comes in the workspace dimensions 2 and 3
(``dim``); :func:`make_robot` builds one by name and dimension,
:func:`robot_for_scene` in the dimension of a scene.
"""

from __future__ import annotations

import inspect
from typing import Any

from ..exceptions import ParameterError
from .base import WORKSPACE_DIMS, OpenLoopPlan, Robot, check_dim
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
    "WORKSPACE_DIMS",
    "make_robot",
    "robot_for_scene",
    "robot_names",
]

#: Registry of robot names to classes.
ROBOTS: dict[str, type[Robot]] = {
    cls.name: cls for cls in (DoubleIntegrator, SingleIntegrator, Unicycle)
}


def robot_names() -> list[str]:
    """Sorted names accepted by :func:`make_robot`."""
    return sorted(ROBOTS)


def make_robot(name: str, dim: int = 2, **params: Any) -> Robot:
    """Build a robot by registry name, for a workspace of dimension ``dim``.

    Parameters
    ----------
    name
        ``"unicycle"``, ``"single-integrator"`` or ``"double-integrator"``.
    dim
        Workspace dimension, 2 (default) or 3 (every built-in robot has both).
    **params
        Keyword parameters of the robot class (see each class for units).

    Raises
    ------
    ParameterError
        For an unknown name, an unknown parameter, an invalid value or a
        ``dim`` other than 2 and 3 (field ``"dim"``).
    """
    try:
        cls = ROBOTS[name]
    except (KeyError, TypeError):
        raise ParameterError("robot", name, f"unknown robot; choose one of {', '.join(robot_names())}") from None
    # Unknown names are checked against the signature rather than by catching
    # TypeError, which would also hide a genuine bug inside a constructor.
    names = [
        p.name
        for p in inspect.signature(cls).parameters.values()
        if p.kind in (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    ]
    accepted = [n for n in names if n != "dim"]
    for key in params:
        if key not in accepted:
            raise ParameterError(f"{name}.{key}", params[key], f"unknown parameter; known: {', '.join(accepted)}")
    dim = check_dim(dim)
    if "dim" in names:
        return cls(dim=dim, **params)
    # A registered robot of one layout (no dim keyword) is planar.
    if dim != 2:
        raise ParameterError("dim", dim, f"robot {name!r} has no {dim}-D form")
    return cls(**params)


def robot_for_scene(name: str, scene: Any, **params: Any) -> Robot:
    """:func:`make_robot` in the scene's dimension (``scene.dim``): a 3-D scene gets the 3-D form.

    Raises
    ------
    ParameterError
        As :func:`make_robot`; on field ``"robot"`` for a scene whose
        dimension no robot has.
    """
    dim = int(scene.dim)
    if dim not in WORKSPACE_DIMS:
        raise ParameterError("robot", name, f"the scene is {dim}-D; robots come in {' and '.join(map(str, WORKSPACE_DIMS))}-D")
    return make_robot(name, dim=dim, **params)
