"""The time-dependent side of a scene: :class:`MovingObstacles`, a layer of :class:`~cbf_ompl.geometry.scene.Scene`.

A scene's ``motions`` (:class:`~cbf_ompl.geometry.motion.Motion` or None,
one per obstacle; empty when nothing moves) say where each obstacle is at
each time; these are the questions about them that do not need the
barriers: where the obstacles are at ``t``, the static scene they make
then, the static part, and the refusal of a moving scene by a component
that plans or checks without time.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import SceneError
from .motion import Motion

if TYPE_CHECKING:
    from .scene import Scene
    from .shapes import Shape

__all__ = ["MovingObstacles", "check_motions"]


def check_motions(motions: Any, count: int, dim: int) -> tuple[Motion | None, ...]:
    """A scene's ``motions``: empty, or one Motion (of the scene's dimension) or None per obstacle."""
    if isinstance(motions, (str, bytes, Mapping)) or not isinstance(motions, Sequence):
        raise SceneError("motions", motions, "expected a list with one Motion or None per obstacle")
    if len(motions) not in (0, count):
        raise SceneError("motions", f"{len(motions)} entries", f"expected one per obstacle ({count})")
    for i, m in enumerate(motions):
        if m is not None and not isinstance(m, Motion):
            raise SceneError(f"obstacles[{i}].motion", m, f"expected a Motion or None, got {type(m).__name__}")
        if m is not None and m.dim != dim:
            raise SceneError(f"obstacles[{i}].velocity", list(m.tail_velocity), f"a {m.dim}-D motion in a {dim}-D scene")
    if all(m is None or m.is_static for m in motions):
        return ()
    return tuple(None if m is None or m.is_static else m for m in motions)


class MovingObstacles:
    """Motion queries of a :class:`~cbf_ompl.geometry.scene.Scene` (its ``obstacles`` and ``motions``)."""

    obstacles: tuple[Shape, ...]
    motions: tuple[Motion | None, ...]

    @property
    def is_moving(self) -> bool:
        """Whether any obstacle moves (:attr:`motions`)."""
        return bool(self.motions)

    def motion(self, i: int) -> Motion | None:
        """How obstacle ``i`` moves, or None for a static one."""
        return self.motions[i] if self.motions else None

    def obstacles_at(self, t: float) -> tuple[Shape, ...]:
        """The obstacles where they are at time ``t`` [s] (static ones unchanged)."""
        if not self.motions:
            return self.obstacles
        out = []
        for ob, m in zip(self.obstacles, self.motions, strict=True):
            if m is None:
                out.append(ob)
            else:
                c = np.asarray(ob.center, dtype=float) + m.offset(float(t))
                out.append(dataclasses.replace(ob, center=tuple(float(x) for x in c)))
        return tuple(out)

    def snapshot(self, t: float = 0.0) -> Scene:
        """A static scene with every obstacle held where it is at time ``t``.

        ``snapshot(0)`` is the scene planned "as if the obstacles stood still".
        """
        if not self.motions:
            return self
        return dataclasses.replace(self, obstacles=self.obstacles_at(t), motions=())

    def static_part(self) -> Scene:
        """The scene without its moving obstacles (itself when nothing moves)."""
        if not self.motions:
            return self
        keep = tuple(ob for ob, m in zip(self.obstacles, self.motions, strict=True) if m is None)
        return dataclasses.replace(self, obstacles=keep, motions=())

    def require_static(self, what: str) -> None:
        """Refuse a moving scene for ``what``, a component that plans or checks without time.

        Raises
        ------
        SceneError
            On the first moving obstacle's motion key.
        """
        for i, m in enumerate(self.motions):
            if m is not None:
                key, value = next(iter(m.to_entry(self.obstacles[i].center).items()))
                raise SceneError(f"obstacles[{i}].{key}", value, f"{what} does not handle moving obstacles")
