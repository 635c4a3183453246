r"""Planning scenes: workspace bounds, elliptic obstacles, start and goal.

A scene is read from a TOML or JSON file (same keys in both)::

    bounds = [[-1.0, 16.0], [-1.0, 16.0]]   # x range, y range of the reference point
    robot_radius = 0.4                      # inflates every obstacle's semi-axes
    start = [1.2, 2.55]                     # start position
    start_yaw = 0.0                         # [deg], optional: used by robots with a heading
    start_velocity = [0.0, 0.0]             # [m/s], optional: used by robots with a velocity
    goal = [15.65, 11.0]                    # centre of the goal disc
    goal_radius = 0.5
    [[obstacles]]
    kind = "circle"
    center = [9.16, 2.8]
    radius = 1.5
    [[obstacles]]
    kind = "ellipse"
    center = [10.0, 10.5]
    semi_axes = [1.8, 0.4]
    angle_deg = 60.0

A scene may also name a ROS ``map_server`` occupancy grid, ``map =
"office.yaml"`` (relative to the scene file), in place of or beside
``obstacles``; ``bounds`` then defaults to the map's extent and
``goal_radius`` to ten cells, and ``unknown = "free"`` frees unknown cells
(see :mod:`cbf_ompl.geometry.mapscene`).

Each obstacle occupies the paper's inflated ellipse
:math:`\{p : (p - c)^\top E (p - c) \le 1\}` with semi-axes
:math:`\tilde a = a + r_r`, :math:`\tilde b = b + r_r`. A point is *free*
when it is strictly outside every obstacle region and inside the bounds
(inclusive). Freedom is decided by the barriers of :mod:`cbf_ompl.geometry.barriers`,
so the steering gate and OMPL's validity checker run the same arithmetic.

Built-in scenes ship in ``cbf_ompl/geometry/scenes/`` and are found by name with
:func:`load_scene`.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import json
import logging
import math
import numbers
import os
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import ParameterError, SceneError
from . import mapscene
from .barriers import STRICT_FLOOR, BarrierSet, EllipseBarrier, HalfPlaneBarrier
from .gridmap import GridMap

__all__ = [
    "Obstacle",
    "RobotLike",
    "Scene",
    "builtin_scene_names",
    "builtin_scene_path",
    "load_scene",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_KINDS = ("circle", "ellipse")
_TOP_REQUIRED = ("start", "goal")
# bounds and goal_radius are required unless a map gives their defaults (the
# map's extent; ten cells).
_TOP_OPTIONAL = (
    "bounds",
    "goal_radius",
    "map",
    "name",
    "obstacles",
    "robot_radius",
    "start_velocity",
    "start_yaw",
    "unknown",
)
_OBSTACLE_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    # kind -> (required keys, optional keys)
    "circle": (("kind", "center", "radius"), ()),
    "ellipse": (("kind", "center", "semi_axes"), ("angle_deg",)),
}
_SUFFIXES = (".json", ".toml")
_START_LENGTHS = (2, 3, 4)
# What a start list of each length is: the position, or one robot's full
# state (kept for older files; start_yaw / start_velocity serve every robot).
_START_FORMS = {2: "(x, y)", 3: "(x, y, yaw)", 4: "(x, y, vx, vy)"}
_TOML_POSITION = re.compile(r"\(at line (\d+), column (\d+)\)")
# Rings x spokes of the goal-disc probe in check_problem: enough to find a
# free sliver of a disc that an obstacle half covers, cheap enough to run on
# every planning request.
_GOAL_PROBE_RINGS = 8
_GOAL_PROBE_SPOKES = 32


class RobotLike(Protocol):
    """What :meth:`Scene.validity_checker` needs from a robot model."""

    def xy_from_ompl(self, state: Any) -> tuple[float, float]:
        """Reference-point position of an OMPL state."""
        ...

    def state_limits_ok_ompl(self, state: Any) -> bool:
        """Whether an OMPL state respects the robot's own limits (e.g. speed)."""
        ...


# --------------------------------------------------------------------------
# Value checks shared by file parsing and direct construction, so that both
# report the same dotted field names.


def _is_number(value: Any) -> bool:
    # bool is an int subclass, but `radius = true` is a typo, not a radius.
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _number(value: Any, field: str) -> float:
    if not _is_number(value):
        raise SceneError(field, value, f"expected a number, got {type(value).__name__}")
    try:
        out = float(value)
    except (OverflowError, ValueError) as e:
        raise SceneError(field, value, "not representable as a float") from e
    if not math.isfinite(out):
        raise SceneError(field, value, "must be finite")
    return out


def _sequence(value: Any, field: str, lengths: Sequence[int]) -> Sequence[Any]:
    if isinstance(value, np.ndarray):
        if value.ndim != 1:
            raise SceneError(field, value.tolist(), f"expected a list, got an array of shape {value.shape}")
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise SceneError(field, value, f"expected a list, got {type(value).__name__}")
    if len(value) not in lengths:
        want = " or ".join(str(n) for n in lengths) if len(lengths) <= 2 else f"{lengths[0]} to {lengths[-1]}"
        raise SceneError(field, _plain(value), f"expected a list of length {want}, got length {len(value)}")
    return value


def _vector(value: Any, field: str, lengths: Sequence[int]) -> tuple[float, ...]:
    seq = _sequence(value, field, lengths)
    return tuple(_number(v, f"{field}[{i}]") for i, v in enumerate(seq))


def _plain(value: Any) -> Any:
    """Value for an error message: tuples and arrays shown as lists."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _check_keys(entry: Mapping[str, Any], prefix: str, required: Sequence[str], optional: Sequence[str]) -> None:
    allowed = set(required) | set(optional)
    for key in entry:
        if key not in allowed:
            field = f"{prefix}.{key}" if prefix else str(key)
            raise SceneError(field, entry[key], f"unknown key; allowed keys are {sorted(allowed)}")
    for key in required:
        if key not in entry:
            field = f"{prefix}.{key}" if prefix else key
            raise SceneError(field, None, "missing required key")


# --------------------------------------------------------------------------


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
        if not isinstance(self.kind, str) or self.kind not in _KINDS:
            raise SceneError("kind", self.kind, f"unknown obstacle kind; expected one of {list(_KINDS)}")
        center = _vector(self.center, "center", (2,))
        semi = _vector(self.semi_axes, "semi_axes", (2,))
        for i, s in enumerate(semi):
            if s < 0.0:
                raise SceneError(f"semi_axes[{i}]", s, "must be non-negative")
        angle = _number(self.angle_deg, "angle_deg")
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
        return cls("circle", _as_pair(center, "center"), (radius, radius))

    @classmethod
    def ellipse(cls, center: ArrayLike, semi_axes: ArrayLike, angle_deg: float = 0.0) -> Obstacle:
        """An elliptic obstacle; ``semi_axes[0]`` lies along ``angle_deg``."""
        return cls("ellipse", _as_pair(center, "center"), _as_pair(semi_axes, "semi_axes"), angle_deg)

    @property
    def radius(self) -> float:
        """Radius of a circle (its first semi-axis for an ellipse)."""
        return self.semi_axes[0]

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
        if not isinstance(kind, str) or kind not in _KINDS:
            raise SceneError(f"{prefix}.kind", kind, f"unknown obstacle kind; expected one of {list(_KINDS)}")
        required, optional = _OBSTACLE_KEYS[kind]
        _check_keys(entry, prefix, required, optional)
        center = _vector(entry["center"], f"{prefix}.center", (2,))
        if kind == "circle":
            r = _number(entry["radius"], f"{prefix}.radius")
            if r < 0.0:
                raise SceneError(f"{prefix}.radius", r, "must be non-negative")
            return cls("circle", (center[0], center[1]), (r, r))
        semi = _vector(entry["semi_axes"], f"{prefix}.semi_axes", (2,))
        for i, s in enumerate(semi):
            if s < 0.0:
                raise SceneError(f"{prefix}.semi_axes[{i}]", s, "must be non-negative")
        angle = _number(entry.get("angle_deg", 0.0), f"{prefix}.angle_deg")
        return cls("ellipse", (center[0], center[1]), (semi[0], semi[1]), angle)


def _as_pair(value: ArrayLike, field: str) -> tuple[float, float]:
    seq = _sequence(value, field, (2,))
    return (seq[0], seq[1])


# --------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Scene:
    """A planning scene; validated on construction.

    Parameters
    ----------
    bounds
        ``((x_lo, x_hi), (y_lo, y_hi))`` for the robot's reference point,
        inclusive, with ``lo < hi``.
    obstacles
        The obstacles, before inflation.
    robot_radius
        Non-negative radius added to every obstacle semi-axis.
    start
        The start position ``(x, y)``; or, as older files give it, a whole
        state: ``(x, y, yaw)`` [yaw in rad] for a robot with a heading,
        ``(x, y, vx, vy)`` for one with a velocity.
    goal
        Centre ``(x, y)`` of the goal disc.
    goal_radius
        Positive radius of the (closed) goal disc.
    name
        Human-readable name; files default it to their stem.
    start_yaw
        Optional start heading [deg] for robots with one (the unicycle);
        others ignore it. Not with a 3-entry ``start``.
    start_velocity
        Optional start velocity ``(vx, vy)`` [m/s] for robots with one (the
        double integrator); others ignore it. Not with a 4-entry ``start``.
    map
        An occupancy grid (:class:`~cbf_ompl.geometry.gridmap.GridMap`) whose blocked
        cells are obstacles too: its cover's circles follow the obstacles in
        :meth:`obstacle_barrier`, and :meth:`is_free` also requires the robot
        disc to touch no blocked cell (see :mod:`cbf_ompl.geometry.mapscene`).

    Raises
    ------
    SceneError
        If any field is malformed; the message names the field and value.

    Notes
    -----
    Barriers are built once at construction: a scene is immutable and its
    validity checker is called millions of times.
    """

    bounds: tuple[tuple[float, float], tuple[float, float]]
    obstacles: tuple[Obstacle, ...]
    robot_radius: float
    start: tuple[float, ...]
    goal: tuple[float, float]
    goal_radius: float
    name: str = ""
    start_yaw: float | None = None
    start_velocity: tuple[float, float] | None = None
    map: GridMap | None = None
    # Derived from the fields above in __post_init__; kept out of eq, hash
    # and repr.
    _map_free: mapscene.MapFreeSpace | None = dataclasses.field(init=False, repr=False, compare=False)
    _obstacle_barrier: EllipseBarrier = dataclasses.field(init=False, repr=False, compare=False)
    _bounds_barrier: HalfPlaneBarrier = dataclasses.field(init=False, repr=False, compare=False)
    _barriers: BarrierSet = dataclasses.field(init=False, repr=False, compare=False)
    # State dimensions for which unused start keys were reported (one INFO line each).
    _unused_logged: set[int] = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        rows = _sequence(self.bounds, "bounds", (2,))
        bounds = []
        for i, row in enumerate(rows):
            lo, hi = _vector(row, f"bounds[{i}]", (2,))
            if not lo < hi:
                raise SceneError(f"bounds[{i}]", [lo, hi], "lower bound must be strictly below upper bound")
            width = hi - lo
            # Sampling, distances and path lengths all work with the width;
            # a width whose square overflows cannot be a state-space bound.
            if not math.isfinite(width * width):
                raise SceneError(f"bounds[{i}]", [lo, hi], "too large for the state space: the squared width overflows a float")
            bounds.append((lo, hi))
        robot_radius = _number(self.robot_radius, "robot_radius")
        if robot_radius < 0.0:
            raise SceneError("robot_radius", robot_radius, "must be non-negative")
        if isinstance(self.obstacles, (str, bytes, Mapping)) or not isinstance(self.obstacles, Sequence):
            raise SceneError("obstacles", self.obstacles, "expected a list of obstacles")
        for i, ob in enumerate(self.obstacles):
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
        start = _vector(self.start, "start", _START_LENGTHS)
        start_yaw = None if self.start_yaw is None else _number(self.start_yaw, "start_yaw")
        start_velocity = None if self.start_velocity is None else _vector(self.start_velocity, "start_velocity", (2,))
        if start_yaw is not None and len(start) == 3:
            reason = "the start already has a yaw (its third entry, in rad); give one of the two"
            raise SceneError("start_yaw", start_yaw, reason)
        if start_velocity is not None and len(start) == 4:
            reason = "the start already has a velocity (its last two entries); give one of the two"
            raise SceneError("start_velocity", list(start_velocity), reason)
        goal = _vector(self.goal, "goal", (2,))
        goal_radius = _number(self.goal_radius, "goal_radius")
        if goal_radius <= 0.0:
            raise SceneError("goal_radius", goal_radius, "must be positive")
        if not isinstance(self.name, str):
            raise SceneError("name", self.name, f"expected a string, got {type(self.name).__name__}")
        try:
            self.name.encode("utf-8")
        except UnicodeEncodeError as e:
            raise SceneError("name", self.name, "not encodable as UTF-8") from e

        set_ = object.__setattr__
        set_(self, "bounds", (bounds[0], bounds[1]))
        set_(self, "obstacles", tuple(self.obstacles))
        set_(self, "robot_radius", robot_radius)
        set_(self, "start", start)
        set_(self, "start_yaw", start_yaw)
        set_(self, "start_velocity", None if start_velocity is None else (start_velocity[0], start_velocity[1]))
        set_(self, "goal", (goal[0], goal[1]))
        set_(self, "goal_radius", goal_radius)
        set_(self, "_unused_logged", set())
        if self.map is not None and not isinstance(self.map, GridMap):
            raise SceneError("map", self.map, f"expected a GridMap, got {type(self.map).__name__}")
        map_free = None if self.map is None else mapscene.MapFreeSpace(self.map, robot_radius, self.bounds)
        set_(self, "_map_free", map_free)
        obstacle_barrier = self._build_obstacle_barrier()
        bounds_barrier = HalfPlaneBarrier.from_box(self.bounds)
        set_(self, "_obstacle_barrier", obstacle_barrier)
        set_(self, "_bounds_barrier", bounds_barrier)
        set_(self, "_barriers", BarrierSet([obstacle_barrier, bounds_barrier]))

    def _build_obstacle_barrier(self) -> EllipseBarrier:
        r = self.robot_radius
        centers = np.array([ob.center for ob in self.obstacles], dtype=float).reshape(-1, 2)
        semi = np.array([ob.semi_axes for ob in self.obstacles], dtype=float).reshape(-1, 2) + r
        angles = np.radians(np.array([ob.angle_deg for ob in self.obstacles], dtype=float))
        if self._map_free is not None:
            # The cover's circles, inflated like every obstacle, after the obstacles.
            cover = self._map_free.cover
            centers = np.vstack([centers, cover.centers])
            semi = np.vstack([semi, np.repeat(cover.radii[:, None] + r, 2, axis=1)])
            angles = np.concatenate([angles, np.zeros(len(cover))])
        return EllipseBarrier(centers, semi, angles)

    # ---------------------------------------------------------------- I/O

    @classmethod
    def from_dict(cls, data: Any, source: str | os.PathLike[str] | None = None) -> Scene:
        """Build a scene from parsed file contents.

        Parameters
        ----------
        data
            The mapping of top-level keys (as read from TOML or JSON).
        source
            Where the data came from, for error messages; its stem is the
            default ``name``.

        Raises
        ------
        SceneError
            On a missing, unknown or invalid key.
        """
        src = None if source is None else str(source)
        try:
            if not isinstance(data, Mapping):
                raise SceneError("(top level)", _plain(data), "expected a table of scene keys")
            _check_keys(data, "", _TOP_REQUIRED, _TOP_OPTIONAL)
            raw_obstacles = data.get("obstacles", [])
            if not isinstance(raw_obstacles, (list, tuple)):
                raise SceneError("obstacles", raw_obstacles, "expected an array of obstacle tables")
            obstacles = tuple(Obstacle.from_dict(entry, f"obstacles[{i}]") for i, entry in enumerate(raw_obstacles))
            default_name = Path(src).stem if src is not None else ""
            grid = mapscene.map_from_keys(data, src)
            for key in ("bounds", "goal_radius"):
                if key not in data and grid is None:
                    raise SceneError(key, None, "missing required key (a map scene has a default)")
            return cls(
                bounds=data["bounds"] if "bounds" in data else grid.extent,  # type: ignore[union-attr]
                map=grid,
                obstacles=obstacles,
                robot_radius=data.get("robot_radius", 0.0),
                start=data["start"],
                goal=data["goal"],
                goal_radius=data["goal_radius"] if "goal_radius" in data else 10.0 * grid.resolution,  # type: ignore[union-attr]
                name=data.get("name", default_name),
                start_yaw=data.get("start_yaw"),
                start_velocity=data.get("start_velocity"),
            )
        except SceneError as e:
            if src is None or e.source is not None:
                raise
            raise SceneError(e.field, e.value, e.reason, source=src, line=e.line) from None

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> Scene:
        """Read a ``.toml`` or ``.json`` scene file.

        Raises
        ------
        SceneError
            If the file is missing, has another extension, does not parse
            (the error carries the line) or holds an invalid scene.
        """
        p = Path(path)
        src = str(p)
        suffix = p.suffix.lower()
        if suffix not in _SUFFIXES:
            raise SceneError("path", src, _bad_suffix(p))
        try:
            raw = p.read_bytes()
        except FileNotFoundError:
            raise SceneError("path", src, "no such file") from None
        except OSError as e:
            raise SceneError("path", src, f"cannot read: {e.strerror or e}") from e
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as e:
            line = raw[: e.start].count(b"\n") + 1
            raise SceneError("file", src, "not valid UTF-8", source=src, line=line) from e
        if suffix == ".toml":
            try:
                data: Any = tomllib.loads(text)
            except tomllib.TOMLDecodeError as e:
                msg = str(e)
                m = _TOML_POSITION.search(msg)
                # tomllib reports "(at end of document)" for truncated input.
                line = int(m.group(1)) if m else text.count("\n") + 1
                reason = f"syntax error at line {line}: {msg}"
                raise SceneError("toml", _line_text(text, line), reason, source=src, line=line) from e
        else:
            try:
                data = json.loads(text)
            except json.JSONDecodeError as e:
                line = e.lineno
                reason = f"syntax error at line {line}: {e.msg}"
                raise SceneError("json", _line_text(text, line), reason, source=src, line=line) from e
        scene = cls.from_dict(data, source=src)
        logger.debug("loaded scene %r from %s: %d obstacles", scene.name, src, len(scene.obstacles))
        return scene

    def to_dict(self) -> dict[str, Any]:
        """The scene as file keys (plain lists, floats and strings); unset optional start keys are left out."""
        out: dict[str, Any] = {
            "name": self.name,
            "bounds": [list(self.bounds[0]), list(self.bounds[1])],
            "robot_radius": self.robot_radius,
            "start": list(self.start),
        }
        if self.start_yaw is not None:
            out["start_yaw"] = self.start_yaw
        if self.start_velocity is not None:
            out["start_velocity"] = list(self.start_velocity)
        out["goal"] = list(self.goal)
        out["goal_radius"] = self.goal_radius
        out["obstacles"] = [ob.to_dict() for ob in self.obstacles]
        out.update(mapscene.map_keys(self.map))
        return out

    def to_json(self) -> str:
        """The scene as JSON text; :meth:`from_file` reads it back exactly."""
        return json.dumps(self.to_dict(), indent=2, ensure_ascii=False) + "\n"

    def to_toml(self) -> str:
        """The scene as TOML text; :meth:`from_file` reads it back exactly."""
        lines = [
            f"name = {_toml_str(self.name)}",
            f"bounds = [{_toml_list(self.bounds[0])}, {_toml_list(self.bounds[1])}]",
            f"robot_radius = {_toml_float(self.robot_radius)}",
            f"start = {_toml_list(self.start)}",
        ]
        if self.start_yaw is not None:
            lines.append(f"start_yaw = {_toml_float(self.start_yaw)}")
        if self.start_velocity is not None:
            lines.append(f"start_velocity = {_toml_list(self.start_velocity)}")
        lines += [f"goal = {_toml_list(self.goal)}", f"goal_radius = {_toml_float(self.goal_radius)}"]
        lines += [f"{key} = {_toml_str(value)}" for key, value in mapscene.map_keys(self.map).items()]
        for ob in self.obstacles:
            lines.append("")
            lines.append("[[obstacles]]")
            for key, value in ob.to_dict().items():
                if isinstance(value, str):
                    lines.append(f"{key} = {_toml_str(value)}")
                elif isinstance(value, list):
                    lines.append(f"{key} = {_toml_list(value)}")
                else:
                    lines.append(f"{key} = {_toml_float(value)}")
        return "\n".join(lines) + "\n"

    def write(self, path: str | os.PathLike[str]) -> None:
        """Write the scene as TOML or JSON, chosen by the file extension.

        Raises
        ------
        SceneError
            If the extension is neither ``.toml`` nor ``.json``.
        """
        p = Path(path)
        suffix = p.suffix.lower()
        if suffix == ".toml":
            text = self.to_toml()
        elif suffix == ".json":
            text = self.to_json()
        else:
            raise SceneError("path", str(p), _bad_suffix(p))
        p.write_text(text, encoding="utf-8")

    # ----------------------------------------------------------- barriers

    def obstacle_barrier(self) -> EllipseBarrier:
        """Barriers of the inflated obstacles, one per obstacle, in file order."""
        return self._obstacle_barrier

    def bounds_barrier(self) -> HalfPlaneBarrier:
        """The four half-plane barriers of the bounds (x_lo, x_hi, y_lo, y_hi)."""
        return self._bounds_barrier

    def barriers(self) -> BarrierSet:
        """Obstacle barriers followed by bounds barriers."""
        return self._barriers

    # ------------------------------------------------------------ queries

    @property
    def start_xy(self) -> tuple[float, float]:
        """Start position ``(x, y)``."""
        return (self.start[0], self.start[1])

    def is_free(self, points: ArrayLike) -> BoolArray:
        """Whether each point (``(N, 2)`` or ``(2,)``) is free, shape ``(N,)``.

        On a map scene a free point is also clear of the grid itself (the
        robot disc touches no blocked cell), which the barriers imply only
        for points reachable from a clear start.
        """
        if self._map_free is None:
            return self.barriers().is_safe(points)
        # As BarrierSet.is_safe (bounds h >= 0, obstacles h > STRICT_FLOOR),
        # with the obstacle barriers evaluated bucket by bucket.
        bounds_h = self._bounds_barrier.compute_barrier(points)  # checks the shape
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        free = (bounds_h >= 0.0).all(axis=1)
        free &= self._map_free.obstacles_safe(self._obstacle_barrier, pts)
        free &= self._map_free.points_clear(pts)
        return free

    def segment_free(self, p0: ArrayLike, p1: ArrayLike) -> BoolArray:
        """Whether each whole straight segment ``p0[i] -> p1[i]`` is free, shape ``(N,)``.

        Exact (closed form per barrier), not sampled. On a map scene the
        robot disc swept along the segment must also touch no blocked cell
        (:meth:`~cbf_ompl.geometry.gridmap.GridMap.segment_clearance`).
        """
        free = self.barriers().segment_is_safe(p0, p1)
        if self._map_free is not None:
            free &= self._map_free.segments_clear(p0, p1)
        return free

    def is_free_xy(self, x: float, y: float) -> bool:
        """Scalar :meth:`is_free`, in plain floats; agrees with it exactly.

        This is the hot path of OMPL's validity checker.
        """
        (x_lo, x_hi), (y_lo, y_hi) = self.bounds
        # The bounds test comes first: it also rejects NaN, for which the
        # ellipse minimum would stay at +inf.
        if not (x_lo <= x <= x_hi and y_lo <= y <= y_hi):
            return False
        if self._map_free is not None:
            return self._map_free.is_free_xy(self._obstacle_barrier, x, y)
        return self._obstacle_barrier.value_at(x, y) > STRICT_FLOOR

    def map_free_space(self) -> mapscene.MapFreeSpace | None:
        """The map's cover, index and grid tests (``None`` without a map)."""
        return self._map_free

    def min_barrier(self, points: ArrayLike) -> FloatArray:
        """Smallest barrier value (obstacles and bounds) at each point, shape ``(N,)``."""
        return self.barriers().min_value(points)

    def goal_contains(self, points: ArrayLike) -> BoolArray:
        """Whether each point lies in the closed goal disc, shape ``(N,)``."""
        pts = np.asarray(points, dtype=float)
        if pts.ndim == 1:
            pts = pts[None, :]
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"points must have shape (N, 2), got {pts.shape}")
        dx = pts[:, 0] - self.goal[0]
        dy = pts[:, 1] - self.goal[1]
        return dx * dx + dy * dy <= self.goal_radius * self.goal_radius

    def start_state(self, state_dim: int) -> FloatArray:
        """The start as a state of ``state_dim`` entries.

        The layout is the robot's: ``(x, y)`` for 2 entries, ``(x, y, yaw)``
        [rad] for 3, ``(x, y, vx, vy)`` for 4 (further entries are 0). The
        yaw comes from a 3-entry ``start`` or from ``start_yaw`` [deg,
        wrapped to ``[-pi, pi)``], the velocity from a 4-entry ``start`` or
        from ``start_velocity``; missing ones are 0. A key the layout has no
        place for is ignored, with one INFO log line per scene and layout.

        Raises
        ------
        SceneError
            On field ``"start"`` if ``start`` is another robot's whole state
            (3 entries for a state without a yaw, 4 for one without a velocity).
        ParameterError
            If ``state_dim`` is not an integer of at least 2.
        """
        if isinstance(state_dim, bool) or not isinstance(state_dim, numbers.Integral) or state_dim < 2:
            raise ParameterError("state_dim", state_dim, "expected an integer >= 2")
        n = int(state_dim)
        form = _START_FORMS.get(n, f"{n} components")
        if len(self.start) > 2 and (n == 2 or (n == 3) != (len(self.start) == 3)):
            given = _START_FORMS[len(self.start)]
            reason = (
                f"has {len(self.start)} entries {given} but the robot's state is {form}; give the position"
                " as start = [x, y] and the rest as start_yaw [deg] / start_velocity [m/s], which every robot accepts"
            )
            raise SceneError("start", list(self.start), reason)
        out = np.zeros(n)
        out[: len(self.start)] = self.start
        unused: list[str] = []
        if self.start_yaw is not None:
            if n == 3:
                out[2] = math.remainder(math.radians(self.start_yaw), 2.0 * math.pi)
                if out[2] >= math.pi:  # remainder gives [-pi, pi]; SE(2) yaw is [-pi, pi)
                    out[2] -= 2.0 * math.pi
            else:
                unused.append("start_yaw")
        if self.start_velocity is not None:
            if n >= 4:
                out[2:4] = self.start_velocity
            else:
                unused.append("start_velocity")
        if unused and n not in self._unused_logged:
            self._unused_logged.add(n)
            keys = " and ".join(unused)
            logger.info("scene %r: %s not used by a robot with state %s; ignored", self.name, keys, form)
        return out

    def with_start_goal(self, start: ArrayLike | None = None, goal: ArrayLike | None = None) -> Scene:
        """A copy with another start and/or goal centre (the command line's ``--start``/``--goal``).

        A ``start`` of 2 entries keeps this scene's ``start_yaw`` and
        ``start_velocity``; one of 3 entries (with its yaw in rad) replaces
        ``start_yaw``, one of 4 replaces ``start_velocity``.

        Raises
        ------
        SceneError
            On field ``"start"`` or ``"goal"`` for a malformed value, as for a file.
        """
        changes: dict[str, Any] = {}
        if start is not None:
            values = _vector(start, "start", _START_LENGTHS)
            changes["start"] = values
            if len(values) == 3:
                changes["start_yaw"] = None
            if len(values) == 4:
                changes["start_velocity"] = None
        if goal is not None:
            changes["goal"] = _vector(goal, "goal", (2,))
        return dataclasses.replace(self, **changes)

    def _blocking_obstacle(self, point: tuple[float, float]) -> int | None:
        h = self._obstacle_barrier.compute_barrier(np.asarray(point, dtype=float))
        inside = np.flatnonzero(h[0] <= 0.0)
        return int(inside[0]) if inside.size else None

    def _in_bounds(self, point: tuple[float, float]) -> bool:
        return bool(self._bounds_barrier.compute_barrier(np.asarray(point, dtype=float)).min() >= 0.0)

    def _goal_probe(self) -> FloatArray:
        rings = np.linspace(0.0, self.goal_radius, _GOAL_PROBE_RINGS + 1)[1:]
        spokes = np.linspace(0.0, 2.0 * np.pi, _GOAL_PROBE_SPOKES, endpoint=False)
        r_grid, t_grid = np.meshgrid(rings, spokes, indexing="ij")
        r, t = r_grid.ravel(), t_grid.ravel()
        ring_pts = np.stack([self.goal[0] + r * np.cos(t), self.goal[1] + r * np.sin(t)], -1)
        pts = np.vstack([np.asarray(self.goal, dtype=float)[None, :], ring_pts])
        # Rounding can push the outer ring a hair outside the closed disc.
        return pts[self.goal_contains(pts)]

    def check_problem(self, state_dim: int) -> None:
        """Check that the scene poses a well-formed problem for a robot.

        Parameters
        ----------
        state_dim
            Dimension of the robot's state (start is padded to it).

        Raises
        ------
        SceneError
            On field ``"start"`` if the start is another robot's whole
            state (see :meth:`start_state`), lies outside the bounds or
            inside an obstacle; on field ``"goal"`` if
            the goal lies outside the bounds, its disc has no free point, or
            its centre lies inside an obstacle.
        """
        self.start_state(state_dim)
        start = self.start_xy
        if not self._in_bounds(start):
            reason = f"position {list(start)} is outside the bounds {_plain(self.bounds)}"
            raise SceneError("start", list(self.start), reason)
        if self._map_free is not None:
            self._map_free.check_point("start", list(self.start), start, len(self.obstacles), self._obstacle_barrier)
        k = self._blocking_obstacle(start)
        if k is not None:
            reason = f"position {list(start)} is inside obstacles[{k}] ({self.obstacles[k].kind})"
            raise SceneError("start", list(self.start), reason)
        goal = self.goal
        if not self._in_bounds(goal):
            raise SceneError("goal", list(goal), f"is outside the bounds {_plain(self.bounds)}")
        # Checked before the centre so that a fully covered disc gets the
        # more telling message.
        if not self.is_free(self._goal_probe()).any():
            reason = f"the goal disc of radius {self.goal_radius} has no free point"
            raise SceneError("goal", list(goal), reason)
        if self._map_free is not None:
            self._map_free.check_point("goal", list(goal), goal, len(self.obstacles), self._obstacle_barrier)
        k = self._blocking_obstacle(goal)
        if k is not None:
            raise SceneError("goal", list(goal), f"is inside obstacles[{k}] ({self.obstacles[k].kind})")

    def validity_checker(self, robot: RobotLike) -> Callable[[Any], bool]:
        """An OMPL state validity function for ``robot`` in this scene.

        Parameters
        ----------
        robot
            Provides ``xy_from_ompl(state)`` and ``state_limits_ok_ompl(state)``.

        Returns
        -------
        Callable
            ``state -> bool``: the robot's own limits hold and its reference
            point is free. Pass it to ``SpaceInformation.setStateValidityChecker``.
        """
        # Bound methods are looked up once here, not on every call.
        xy_from_ompl = robot.xy_from_ompl
        limits_ok = robot.state_limits_ok_ompl
        is_free_xy = self.is_free_xy

        def is_valid(state: Any) -> bool:
            if not limits_ok(state):
                return False
            x, y = xy_from_ompl(state)
            return is_free_xy(x, y)

        return is_valid


def _bad_suffix(path: Path) -> str:
    return f"unsupported extension {path.suffix!r}; expected one of {list(_SUFFIXES)}"


def _line_text(text: str, line: int) -> str:
    lines = text.splitlines()
    return lines[line - 1] if 1 <= line <= len(lines) else ""


def _toml_float(value: float) -> str:
    # repr is the shortest text that reads back to the same float, and its
    # forms ("1.5", "1e-05", "1e+16", "-0.0") are all TOML floats.
    return repr(float(value))


def _toml_list(values: Sequence[float]) -> str:
    return "[" + ", ".join(_toml_float(v) for v in values) + "]"


def _toml_str(value: str) -> str:
    out = ['"']
    for ch in value:
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


# ------------------------------------------------------------ built-ins


def _scenes_dir() -> Any:
    return importlib.resources.files("cbf_ompl.geometry").joinpath("scenes")


def builtin_scene_names() -> list[str]:
    """Names of the scenes shipped with the package, sorted."""
    suffix = ".toml"
    names = (entry.name for entry in _scenes_dir().iterdir())
    return sorted(n[: -len(suffix)] for n in names if n.endswith(suffix))


def builtin_scene_path(name: str) -> Path:
    """Path of the built-in scene file ``name``.

    Raises
    ------
    SceneError
        On field ``"scene"`` if there is no such built-in scene.
    """
    names = builtin_scene_names()
    if name not in names:
        raise SceneError("scene", name, f"no such built-in scene; built-in scenes are {names}")
    return Path(str(_scenes_dir().joinpath(f"{name}.toml")))


def load_scene(name_or_path: str | os.PathLike[str]) -> Scene:
    """Load a built-in scene by name, or a scene file by path.

    A built-in name wins over a file of the same name in the working
    directory.

    Raises
    ------
    SceneError
        On field ``"scene"`` if the argument is neither a built-in name nor
        an existing file; otherwise as :meth:`Scene.from_file`.
    """
    if isinstance(name_or_path, str) and name_or_path in builtin_scene_names():
        return Scene.from_file(builtin_scene_path(name_or_path))
    p = Path(name_or_path)
    if p.is_file():
        return Scene.from_file(p)
    raise SceneError(
        "scene",
        str(name_or_path),
        f"neither a built-in scene nor an existing file; built-in scenes are {builtin_scene_names()}",
    )
