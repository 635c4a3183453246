r"""A robot's start state, assembled from the scene's start keys.

A scene gives the start as keys, not as a state: ``start`` (the position,
``D`` entries), ``start_yaw`` [deg] for a robot with a heading and
``start_velocity`` (``D`` entries) for one with a velocity. The robot says
where each goes in its state (:meth:`~cbf_ompl.robots.Robot.start_yaw_index`,
:meth:`~cbf_ompl.robots.Robot.start_velocity_slice`); the rest is 0. Older
2-D files may give a whole state as ``start``: ``(x, y, yaw)`` [yaw in rad]
for a robot whose state is exactly that, ``(x, y, vx, vy)`` for one with a
velocity after its position; they stay accepted in 2-D only.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import ParameterError, SceneError

if TYPE_CHECKING:
    from .base import FloatArray, Robot

__all__ = [
    "assemble_start",
    "check_scene_dim",
    "start_of_size",
]

logger = logging.getLogger("cbf_ompl.geometry.scene")

# What a 2-D start list of each length is: the position, or one robot's full
# state (kept for older files; start_yaw / start_velocity serve every robot).
_START_FORMS = {2: "(x, y)", 3: "(x, y, yaw)", 4: "(x, y, vx, vy)"}


def check_scene_dim(robot: Robot, scene: Any) -> None:
    """Refuse a scene whose dimension is not the robot's workspace dimension.

    Raises
    ------
    ParameterError
        On field ``"robot"``, naming the robot and both dimensions.
    """
    D, dim = robot.workspace_dim, int(scene.dim)
    if D != dim:
        hint = (
            f"build it with dim={dim} (make_robot({robot.name!r}, dim={dim}) or robot_for_scene)"
            if dim in (2, 3)
            else "no robot has that dimension"
        )
        raise ParameterError("robot", f"{robot.name} ({D}-D)", f"the scene {scene.name!r} is {dim}-D; {hint}")


def _form(robot: Robot) -> str:
    """The robot's state layout in words, for messages."""
    n, D = robot.state_dim, robot.workspace_dim
    if D == 2 and n in _START_FORMS and _legacy_ok(robot, n):
        return _START_FORMS[n]
    return f"{n} components"


def _legacy_ok(robot: Robot, length: int) -> bool:
    """Whether a 2-D ``start`` of ``length`` entries is this robot's whole state (or its position)."""
    if length == 2:
        return True
    if length == 3:
        return robot.state_dim == 3 and robot.start_yaw_index() == 2
    vel = robot.start_velocity_slice()
    return length == 4 and vel is not None and (vel.start, vel.stop) == (2, 4)


def _yaw_rad(deg: float) -> float:
    """``deg`` in rad, wrapped to ``[-pi, pi)`` (SO(2)'s range)."""
    yaw = math.remainder(math.radians(deg), 2.0 * math.pi)
    if yaw >= math.pi:  # remainder gives [-pi, pi]
        yaw -= 2.0 * math.pi
    return yaw


def _log_unused(robot: Robot, scene: Any, unused: list[str]) -> None:
    """One INFO line per scene and state layout for start keys the robot has no place for."""
    form = _form(robot)
    logged = getattr(scene, "_unused_logged", None)
    key = (robot.workspace_dim, robot.state_dim, form)
    if logged is not None:
        if key in logged:
            return
        logged.add(key)
    keys = " and ".join(unused)
    logger.info("scene %r: %s not used by a robot with state %s; ignored", scene.name, keys, form)


def assemble_start(robot: Robot, scene: Any) -> FloatArray:
    """The start state of ``robot`` in ``scene``, shape ``(robot.state_dim,)``.

    The position is ``scene.start`` (``D`` entries); the entry at
    ``robot.start_yaw_index()`` is ``start_yaw`` [deg] in rad, wrapped to
    ``[-pi, pi)``; ``robot.start_velocity_slice()`` gets ``start_velocity``;
    everything else is 0. In 2-D a 3-entry ``start`` is the whole
    ``(x, y, yaw)`` state of a robot whose state is that, a 4-entry one
    ``(x, y, vx, vy)`` of a robot with a velocity. A key the layout has no
    place for is ignored, with one INFO line per scene and layout.

    Raises
    ------
    ParameterError
        On ``"robot"`` if the robot's workspace dimension is not the scene's.
    SceneError
        On ``"start"`` for another robot's whole state (2-D) or a start
        whose length is not the workspace dimension (3-D); on
        ``"start_velocity"`` for a velocity of the wrong length.
    """
    check_scene_dim(robot, scene)
    D, n = robot.workspace_dim, int(robot.state_dim)
    start = tuple(float(v) for v in scene.start)
    yaw_at, vel_at = robot.start_yaw_index(), robot.start_velocity_slice()
    if len(start) != D:
        if D != 2:
            reason = f"has {len(start)} entries but the scene is {D}-D: give the position as start = [x, y, z]"
            raise SceneError("start", list(start), reason)
        if not _legacy_ok(robot, len(start)):
            given = _START_FORMS.get(len(start), f"{len(start)} components")
            reason = (
                f"has {len(start)} entries {given} but the robot's state is {_form(robot)}; give the position"
                " as start = [x, y] and the rest as start_yaw [deg] / start_velocity [m/s], which every robot accepts"
            )
            raise SceneError("start", list(start), reason)
    out = np.zeros(n)
    out[: len(start)] = start
    unused: list[str] = []
    if scene.start_yaw is not None:
        if yaw_at is not None:
            out[yaw_at] = _yaw_rad(float(scene.start_yaw))
        else:
            unused.append("start_yaw")
    if scene.start_velocity is not None:
        if vel_at is not None:
            velocity = tuple(float(v) for v in scene.start_velocity)
            if len(velocity) != D:
                raise SceneError("start_velocity", list(velocity), f"must have {D} entries (the scene is {D}-D)")
            out[vel_at] = velocity
        else:
            unused.append("start_velocity")
    if unused:
        _log_unused(robot, scene, unused)
    return out


class _SizeLayout:
    """The start layout of a robot known only by its state size (:meth:`Scene.start_state`'s older form).

    In 2-D the older layouts: ``(x, y)``, ``(x, y, yaw)``, ``(x, y, vx, vy, ...)``;
    in 3-D the built-in robots': ``(x, y, z)``, ``(x, y, z, yaw)``,
    ``(x, y, z, vx, vy, vz)``; anything else gets its position only.
    """

    name = "robot"

    def __init__(self, workspace_dim: int, state_dim: int) -> None:
        self.workspace_dim = workspace_dim
        self.state_dim = state_dim

    def start_yaw_index(self) -> int | None:
        D, n = self.workspace_dim, self.state_dim
        return D if n == D + 1 else None

    def start_velocity_slice(self) -> slice | None:
        D, n = self.workspace_dim, self.state_dim
        ok = n >= 2 * D if D == 2 else n == 2 * D
        return slice(D, 2 * D) if ok else None


def start_of_size(scene: Any, state_dim: Any) -> FloatArray:
    """The start as a state of ``state_dim`` entries in the layout its size implies (see :class:`_SizeLayout`).

    Raises
    ------
    ParameterError
        On ``"state_dim"`` unless it is an integer of at least the scene's dimension.
    SceneError
        As :func:`assemble_start`.
    """
    D = int(scene.dim)
    if isinstance(state_dim, bool) or not isinstance(state_dim, (int, np.integer)) or state_dim < D:
        raise ParameterError("state_dim", state_dim, f"expected an integer >= {D}")
    return assemble_start(_SizeLayout(D, int(state_dim)), scene)  # type: ignore[arg-type]
