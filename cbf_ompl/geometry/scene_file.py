r"""Scene files: reading and writing the TOML and JSON forms of a scene.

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

A 3-D scene has three ranges in ``bounds`` and three entries in ``start``,
``goal`` and ``start_velocity``; its obstacles are the 3-D kinds
(``sphere``, ``ellipsoid``, ...), each kind's keys checked by its shape
module (:mod:`cbf_ompl.geometry.shapes`)::

    bounds = [[0.0, 10.0], [0.0, 10.0], [0.0, 4.0]]
    start = [1.0, 1.0, 1.0]
    goal = [9.0, 9.0, 2.0]
    goal_radius = 0.5
    [[obstacles]]
    kind = "ellipsoid"
    center = [5.0, 5.0, 2.0]
    semi_axes = [2.0, 1.0, 0.5]
    rpy_deg = [0.0, 0.0, 30.0]                # R = Rz(yaw) Ry(pitch) Rx(roll)

A scene may also name a ROS ``map_server`` occupancy grid, ``map =
"office.yaml"`` (relative to the scene file), in place of or beside
``obstacles``; ``bounds`` then defaults to the map's extent and
``goal_radius`` to ten cells, and ``unknown = "free"`` frees unknown cells
(see :mod:`cbf_ompl.geometry.mapscene`).

Errors are :class:`~cbf_ompl.exceptions.SceneError` naming the dotted field,
the value, the file and, for syntax errors, the line. Writing is exact:
:func:`read_scene_file` reads back what :func:`scene_to_toml` and
:func:`scene_to_json` write. :class:`~cbf_ompl.geometry.scene.Scene` offers
these as ``from_file``, ``from_dict``, ``to_toml``, ``to_json`` and ``write``.
"""

from __future__ import annotations

import json
import logging
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from ..exceptions import SceneError
from . import mapscene
from .motion import MOTION_KEYS, Motion, parse_motion
from .scene_checks import check_keys, check_regular_file, plain
from .shapes import Shape, kinds, shape_for_kind

if TYPE_CHECKING:
    from .scene import Scene

__all__ = [
    "MAX_NESTING",
    "SUFFIXES",
    "parse_obstacle",
    "read_scene_file",
    "scene_from_dict",
    "scene_to_dict",
    "scene_to_json",
    "scene_to_toml",
    "write_scene",
]

logger = logging.getLogger(__name__)

S = TypeVar("S", bound="Scene")

_TOP_REQUIRED = ("start", "goal")
# bounds and goal_radius are required unless a map gives their defaults (the
# map's extent; ten cells).
_TOP_OPTIONAL = (
    "bounds",
    "goal_radius",
    "inflation",
    "map",
    "name",
    "obstacles",
    "robot_radius",
    "start_velocity",
    "start_yaw",
    "unknown",
)
#: File extensions a scene file may have.
SUFFIXES = (".json", ".toml")
#: Deepest nesting of arrays and tables a scene file may have. A scene needs
#: 4 (top level, obstacles, one obstacle, its centre); deeper data is refused
#: before it reaches code that recurses (repr, the field checks).
MAX_NESTING = 32
_TOML_POSITION = re.compile(r"\(at line (\d+), column (\d+)\)")
_BOM = "\ufeff"


def scene_from_dict(cls: type[S], data: Any, source: str | os.PathLike[str] | None = None) -> S:
    """Build a scene from parsed file contents.

    Parameters
    ----------
    cls
        The scene class to build (:class:`~cbf_ompl.geometry.scene.Scene` or a subclass).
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
            raise SceneError("(top level)", plain(data), "expected a table of scene keys")
        check_keys(data, "", _TOP_REQUIRED, _TOP_OPTIONAL)
        raw_obstacles = data.get("obstacles", [])
        if not isinstance(raw_obstacles, (list, tuple)):
            raise SceneError("obstacles", raw_obstacles, "expected an array of obstacle tables")
        dim = _file_dim(data)
        parsed = [parse_moving_obstacle(entry, dim, f"obstacles[{i}]") for i, entry in enumerate(raw_obstacles)]
        obstacles = tuple(shape for shape, _ in parsed)
        motions = tuple(motion for _, motion in parsed) if any(m is not None for _, m in parsed) else ()
        default_name = Path(src).stem if src is not None else ""
        grid = mapscene.map_from_keys(data, src)
        for key in ("bounds", "goal_radius"):
            if key not in data and grid is None:
                raise SceneError(key, None, "missing required key (a map scene has a default)")
        return cls(
            bounds=data["bounds"] if "bounds" in data else grid.extent,  # type: ignore[union-attr]
            map=grid,
            obstacles=obstacles,
            motions=motions,
            robot_radius=data.get("robot_radius", 0.0),
            start=data["start"],
            goal=data["goal"],
            goal_radius=data["goal_radius"] if "goal_radius" in data else 10.0 * grid.resolution,  # type: ignore[union-attr]
            name=data.get("name", default_name),
            start_yaw=data.get("start_yaw"),
            start_velocity=data.get("start_velocity"),
            inflation=data.get("inflation", "contain"),
        )
    except SceneError as e:
        if src is None or e.source is not None:
            raise
        raise SceneError(e.field, e.value, e.reason, source=src, line=e.line) from None


def _file_dim(data: Mapping[str, Any]) -> int:
    """The dimension the obstacles are parsed for: the number of ``bounds`` ranges (the scene checks them)."""
    bounds = data.get("bounds")
    if isinstance(bounds, (list, tuple)) and len(bounds) in (2, 3):
        return len(bounds)
    return 2


def parse_obstacle(entry: Any, dim: int, prefix: str) -> Shape:
    """One obstacle entry of a ``dim``-D scene, parsed by the shape that owns its ``kind``.

    Raises
    ------
    SceneError
        On ``prefix`` (not a table), ``prefix.kind`` (missing or unknown) or
        the key the shape refuses.
    """
    if not isinstance(entry, Mapping):
        raise SceneError(prefix, entry, f"expected a table of obstacle keys, got {type(entry).__name__}")
    if "kind" not in entry:
        raise SceneError(f"{prefix}.kind", None, "missing required key")
    kind = entry["kind"]
    try:
        cls = shape_for_kind(kind)
    except (KeyError, TypeError):
        raise SceneError(f"{prefix}.kind", kind, f"unknown obstacle kind; expected one of {list(kinds())}") from None
    return cls.from_entry(entry, dim, prefix)


def parse_moving_obstacle(entry: Any, dim: int, prefix: str) -> tuple[Shape, Motion | None]:
    """One obstacle entry with its optional ``velocity`` or ``path`` (:func:`~cbf_ompl.geometry.motion.parse_motion`).

    A ``path`` obstacle may leave out ``center``: it is the path's position at
    :math:`t = 0`.
    """
    if not isinstance(entry, Mapping):
        return parse_obstacle(entry, dim, prefix), None
    motion, origin = parse_motion(entry, dim, prefix)
    if motion is None:
        return parse_obstacle(entry, dim, prefix), None
    shape_keys = {k: v for k, v in entry.items() if k not in MOTION_KEYS}
    if origin is not None:
        shape_keys["center"] = list(origin)
    return parse_obstacle(shape_keys, dim, prefix), motion


def _reject_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    # json keeps the last of repeated keys silently; TOML and the map YAML
    # refuse them, and so do JSON scenes.
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key, value)
        out[key] = value
    return out


class _DuplicateKey(Exception):
    def __init__(self, key: str, value: Any) -> None:
        super().__init__(key)
        self.key = key
        self.value = value


def _check_nesting(data: Any, src: str) -> None:
    """Refuse data nested deeper than :data:`MAX_NESTING` (iteratively: no recursion)."""
    stack: list[tuple[Any, str, int]] = [(data, "", 1)]
    while stack:
        value, field, depth = stack.pop()
        if isinstance(value, Mapping):
            items: Any = ((f"{field}.{k}" if field else str(k), v) for k, v in value.items())
        elif isinstance(value, list):
            items = ((f"{field}[{i}]", v) for i, v in enumerate(value))
        else:
            continue
        if depth > MAX_NESTING:
            reason = f"nested deeper than {MAX_NESTING} levels of arrays and tables; a scene needs 4"
            raise SceneError(field or "(top level)", "...", reason, source=src)
        stack.extend((v, f, depth + 1) for f, v in items)


def _parse(text: str, suffix: str, src: str) -> Any:
    """The TOML or JSON data of ``text``; syntax errors carry their line."""
    if suffix == ".toml":
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            msg = str(e)
            m = _TOML_POSITION.search(msg)
            # tomllib reports "(at end of document)" for truncated input.
            line = int(m.group(1)) if m else text.count("\n") + 1
            reason = f"syntax error at line {line}: {msg}"
            raise SceneError("toml", _line_text(text, line), reason, source=src, line=line) from e
    try:
        return json.loads(text, object_pairs_hook=_reject_duplicates)
    except json.JSONDecodeError as e:
        line = e.lineno
        reason = f"syntax error at line {line}: {e.msg}"
        raise SceneError("json", _line_text(text, line), reason, source=src, line=line) from e
    except _DuplicateKey as e:
        # The repeated value may be a whole array or table: its kind is enough.
        value = e.value if not isinstance(e.value, (list, dict)) else f"<{type(e.value).__name__}>"
        reason = "repeated key in one JSON object (json would keep the last silently; a scene refuses it)"
        raise SceneError(e.key, value, reason, source=src) from None


def read_scene_file(cls: type[S], path: str | os.PathLike[str]) -> S:
    """Read a ``.toml`` or ``.json`` scene file into a ``cls`` (built by its ``from_dict``).

    The file must be UTF-8; a leading byte-order mark is skipped. A JSON
    object with a repeated key is refused (as TOML does), and so is data
    nested deeper than :data:`MAX_NESTING`.

    Raises
    ------
    SceneError
        If the path is not a path, the file is missing or not a regular file
        (a directory, a FIFO), has another extension, does not parse (the
        error carries the line) or holds an invalid scene.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise SceneError("path", path, f"expected a file path (str or os.PathLike), got {type(path).__name__}")
    p = Path(path)
    src = str(p)
    suffix = p.suffix.lower()
    if p.exists():
        # What the path is (a directory, a FIFO) says more than its extension.
        check_regular_file("path", p)
    if suffix not in SUFFIXES:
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
    # Some editors write a byte-order mark; neither parser accepts one.
    text = text.removeprefix(_BOM)
    try:
        data = _parse(text, suffix, src)
    except RecursionError:
        reason = "nested too deeply to parse (a scene needs 4 levels of arrays and tables)"
        raise SceneError(suffix[1:], "...", reason, source=src) from None
    _check_nesting(data, src)
    scene = cls.from_dict(data, source=src)
    logger.debug("loaded scene %r from %s: %d obstacles", scene.name, src, len(scene.obstacles))
    return scene


def scene_to_dict(scene: Scene) -> dict[str, Any]:
    """The scene as file keys (plain lists, floats and strings); unset optional start keys are left out."""
    out: dict[str, Any] = {
        "name": scene.name,
        "bounds": [list(b) for b in scene.bounds],
        "robot_radius": scene.robot_radius,
        "start": list(scene.start),
    }
    if scene.inflation != "contain":
        out["inflation"] = scene.inflation
    if scene.start_yaw is not None:
        out["start_yaw"] = scene.start_yaw
    if scene.start_velocity is not None:
        out["start_velocity"] = list(scene.start_velocity)
    out["goal"] = list(scene.goal)
    out["goal_radius"] = scene.goal_radius
    out["obstacles"] = [_obstacle_entry(scene, i) for i in range(len(scene.obstacles))]
    out.update(mapscene.map_keys(scene.map))
    return out


def _obstacle_entry(scene: Scene, i: int) -> dict[str, Any]:
    ob = scene.obstacles[i]
    entry = ob.to_entry()
    motion = scene.motion(i)
    if motion is not None:
        entry.update(motion.to_entry(ob.center))
        if "path" in entry:
            entry.pop("center", None)
    return entry


def scene_to_json(scene: Scene) -> str:
    """The scene as JSON text; :func:`read_scene_file` reads it back exactly."""
    return json.dumps(scene_to_dict(scene), indent=2, ensure_ascii=False) + "\n"


def scene_to_toml(scene: Scene) -> str:
    """The scene as TOML text; :func:`read_scene_file` reads it back exactly."""
    lines = [
        f"name = {_toml_str(scene.name)}",
        "bounds = [" + ", ".join(_toml_list(b) for b in scene.bounds) + "]",
        f"robot_radius = {_toml_float(scene.robot_radius)}",
        f"start = {_toml_list(scene.start)}",
    ]
    if scene.inflation != "contain":
        lines.append(f"inflation = {_toml_str(scene.inflation)}")
    if scene.start_yaw is not None:
        lines.append(f"start_yaw = {_toml_float(scene.start_yaw)}")
    if scene.start_velocity is not None:
        lines.append(f"start_velocity = {_toml_list(scene.start_velocity)}")
    lines += [f"goal = {_toml_list(scene.goal)}", f"goal_radius = {_toml_float(scene.goal_radius)}"]
    lines += [f"{key} = {_toml_str(value)}" for key, value in mapscene.map_keys(scene.map).items()]
    for i in range(len(scene.obstacles)):
        lines.append("")
        lines.append("[[obstacles]]")
        for key, value in _obstacle_entry(scene, i).items():
            if isinstance(value, str):
                lines.append(f"{key} = {_toml_str(value)}")
            elif isinstance(value, list) and value and isinstance(value[0], list):
                lines.append(f"{key} = [" + ", ".join(_toml_list(v) for v in value) + "]")
            elif isinstance(value, list):
                lines.append(f"{key} = {_toml_list(value)}")
            else:
                lines.append(f"{key} = {_toml_float(value)}")
    return "\n".join(lines) + "\n"


def write_scene(scene: Scene, path: str | os.PathLike[str]) -> None:
    """Write the scene as TOML or JSON, chosen by the file extension.

    Raises
    ------
    SceneError
        If the extension is neither ``.toml`` nor ``.json``.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".toml":
        text = scene_to_toml(scene)
    elif suffix == ".json":
        text = scene_to_json(scene)
    else:
        raise SceneError("path", str(p), _bad_suffix(p))
    p.write_text(text, encoding="utf-8")


def _bad_suffix(path: Path) -> str:
    return f"unsupported extension {path.suffix!r}; expected one of {list(SUFFIXES)}"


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
