"""One elliptic (or circular) obstacle of a scene, before inflation by the robot radius."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

from numpy.typing import ArrayLike

from ..exceptions import SceneError
from .scene_checks import as_pair, check_keys, check_number, check_vector

__all__ = ["KINDS", "Obstacle", "check_obstacles"]

#: Obstacle kinds a scene file may name.
KINDS = ("circle", "ellipse")
_OBSTACLE_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    # kind -> (required keys, optional keys)
    "circle": (("kind", "center", "radius"), ()),
    "ellipse": (("kind", "center", "semi_axes"), ("angle_deg",)),
}


@dataclasses.dataclass(frozen=True)
class Obstacle:
    """One elliptic obstacle, before inflation by the robot radius.

    Parameters
    ----------
    kind
        ``"circle"`` or ``"ellipse"``. A circle has equal semi-axes and no
        orientation; it is written back to files with a ``radius`` key.
    center
        Centre ``(x, y)``.
    semi_axes
        Semi-axes ``(a, b)``, non-negative; ``a`` lies along ``angle_deg``.
    angle_deg
        Orientation of the first semi-axis in degrees, counter-clockwise
        from the x axis. Must be 0 for a circle.

    Raises
    ------
    SceneError
        If a field is of the wrong type, non-finite or out of range.
    """

    kind: str
    center: tuple[float, float]
    semi_axes: tuple[float, float]
    angle_deg: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or self.kind not in KINDS:
            raise SceneError("kind", self.kind, f"unknown obstacle kind; expected one of {list(KINDS)}")
        center = check_vector(self.center, "center", (2,))
        semi = check_vector(self.semi_axes, "semi_axes", (2,))
        for i, s in enumerate(semi):
            if s < 0.0:
                raise SceneError(f"semi_axes[{i}]", s, "must be non-negative")
        angle = check_number(self.angle_deg, "angle_deg")
        if self.kind == "circle":
            if semi[0] != semi[1]:
                raise SceneError("semi_axes", list(semi), "a circle needs equal semi-axes")
            if angle != 0.0:
                raise SceneError("angle_deg", angle, "a circle has no orientation; use 0")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "semi_axes", semi)
        object.__setattr__(self, "angle_deg", angle)

    @classmethod
    def circle(cls, center: ArrayLike, radius: float) -> Obstacle:
        """A circular obstacle of the given radius."""
        return cls("circle", as_pair(center, "center"), (radius, radius))

    @classmethod
    def ellipse(cls, center: ArrayLike, semi_axes: ArrayLike, angle_deg: float = 0.0) -> Obstacle:
        """An elliptic obstacle; ``semi_axes[0]`` lies along ``angle_deg``."""
        return cls("ellipse", as_pair(center, "center"), as_pair(semi_axes, "semi_axes"), angle_deg)

    @property
    def radius(self) -> float:
        """Radius of a circle (its first semi-axis for an ellipse)."""
        return self.semi_axes[0]

    def distance(self, points: Any) -> Any:
        """Exact Euclidean distance of each ``(N, 2)`` point to the bare obstacle (0 inside), shape ``(N,)``.

        The 2-D form of ``Shape.distance`` (issue 23): the verifier and the
        clearance metric use only this.
        """
        from ..app.metrics import ellipse_distance  # the one Eberly implementation

        return ellipse_distance(points, self.center, self.semi_axes, self.angle_deg)

    def to_dict(self) -> dict[str, Any]:
        """The obstacle as a file entry (a circle with ``radius``)."""
        if self.kind == "circle":
            return {"kind": "circle", "center": list(self.center), "radius": self.semi_axes[0]}
        return {
            "kind": "ellipse",
            "center": list(self.center),
            "semi_axes": list(self.semi_axes),
            "angle_deg": self.angle_deg,
        }

    @classmethod
    def from_dict(cls, entry: Any, prefix: str = "obstacle") -> Obstacle:
        """Parse one file entry; error fields are prefixed with ``prefix``.

        Parameters
        ----------
        entry
            A mapping with ``kind`` and the keys of that kind.
        prefix
            Dotted name of the entry in error messages, e.g. ``"obstacles[2]"``.

        Raises
        ------
        SceneError
            On a missing, unknown or invalid key.
        """
        if not isinstance(entry, Mapping):
            raise SceneError(prefix, entry, f"expected a table of obstacle keys, got {type(entry).__name__}")
        if "kind" not in entry:
            raise SceneError(f"{prefix}.kind", None, "missing required key")
        kind = entry["kind"]
        if not isinstance(kind, str) or kind not in KINDS:
            raise SceneError(f"{prefix}.kind", kind, f"unknown obstacle kind; expected one of {list(KINDS)}")
        required, optional = _OBSTACLE_KEYS[kind]
        check_keys(entry, prefix, required, optional)
        center = check_vector(entry["center"], f"{prefix}.center", (2,))
        if kind == "circle":
            r = check_number(entry["radius"], f"{prefix}.radius")
            if r < 0.0:
                raise SceneError(f"{prefix}.radius", r, "must be non-negative")
            return cls("circle", (center[0], center[1]), (r, r))
        semi = check_vector(entry["semi_axes"], f"{prefix}.semi_axes", (2,))
        for i, s in enumerate(semi):
            if s < 0.0:
                raise SceneError(f"{prefix}.semi_axes[{i}]", s, "must be non-negative")
        angle = check_number(entry.get("angle_deg", 0.0), f"{prefix}.angle_deg")
        return cls("ellipse", (center[0], center[1]), (semi[0], semi[1]), angle)


def check_obstacles(obstacles: Any, robot_radius: float) -> None:
    """A scene's ``obstacles``: a list of :class:`Obstacle` whose inflated semi-axes floating point can invert."""
    if isinstance(obstacles, (str, bytes, Mapping)) or not isinstance(obstacles, Sequence):
        raise SceneError("obstacles", obstacles, "expected a list of obstacles")
    for i, ob in enumerate(obstacles):
        if not isinstance(ob, Obstacle):
            raise SceneError(f"obstacles[{i}]", ob, f"expected an Obstacle, got {type(ob).__name__}")
        field = f"obstacles[{i}].radius" if ob.kind == "circle" else f"obstacles[{i}].semi_axes"
        value = ob.semi_axes[0] if ob.kind == "circle" else list(ob.semi_axes)
        if robot_radius == 0.0 and min(ob.semi_axes) == 0.0:
            raise SceneError(field, value, "a zero semi-axis needs a positive robot_radius")
        for semi in ob.semi_axes:
            inflated = semi + robot_radius
            sq = inflated * inflated
            # The barrier divides by the squared inflated semi-axis.
            if not (0.0 < sq < math.inf and 1.0 / sq < math.inf):
                raise SceneError(field, value, "inflated semi-axis too small or too large for floating point")
