r"""ROS ``map_server`` map files: the flat YAML and its PGM or PNG image.

A map is a YAML file in the flat ``key: value`` form of ROS ``map_server``::

    image: office.pgm          # PGM or PNG, relative to the YAML file
    resolution: 0.05           # cell side s [m]
    origin: [-1.0, -1.0, 0.0]  # x, y of the lower-left corner of the image; yaw must be 0
    negate: 0
    occupied_thresh: 0.65
    free_thresh: 0.196
    mode: trinary              # trinary, scale or raw

Each pixel becomes one cell (``map_server``'s rules): with the colour mean
:math:`c \in [0, 255]` (alpha excluded) and :math:`c \leftarrow 255 - c` when
``negate``, the occupancy is :math:`p = (255 - c)/255`; a cell is occupied
when :math:`p >` ``occupied_thresh``, free when :math:`p <` ``free_thresh``,
and otherwise unknown (``trinary``) or occupied (``scale``: an in-between
probability is not free; a transparent pixel is unknown). In ``raw`` mode the
value :math:`c` itself is the cell: 0 free, 255 unknown, anything else
occupied.

The grid itself (cells, geometry, distances) is :class:`~cbf_ompl.geometry.gridmap.GridMap`.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import SceneError
from .gridmap import FREE, MAX_MAP_CELLS, OCCUPIED, UNKNOWN, GridMap
from .scene_checks import check_regular_file

__all__ = [
    "MAP_MODES",
    "MAX_MAP_CELLS",
    "classify",
    "load_map",
    "parse_map_yaml",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

MAP_MODES = ("trinary", "scale", "raw")

_REQUIRED = ("image", "resolution", "origin")
_DEFAULTS: dict[str, Any] = {"negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary"}
_KEY = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\s*:\s*(.*)$")
_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


# ------------------------------------------------------------------ YAML


def _scalar(text: str, field: str) -> Any:
    """One flat YAML scalar: quoted string, number, boolean or bare string."""
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    if _NUMBER.match(text):
        return float(text) if any(ch in text for ch in ".eE") else int(text)
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    if text[:1] in "[]{}&*!|>%@`":
        raise SceneError(field, text, "not a flat map_server value (expected a number, a string or a [list])")
    return text


def _strip_comment(text: str) -> str:
    if text[:1] in "'\"":
        close = text.find(text[0], 1)
        if close > 0:
            rest = text[close + 1 :].lstrip()
            if rest and not rest.startswith("#"):
                raise SceneError("yaml", text, "unexpected text after a quoted string")
            return text[: close + 1]
    hash_at = text.find(" #")
    if text.startswith("#"):
        return ""
    return (text[:hash_at] if hash_at >= 0 else text).strip()


def parse_map_yaml(text: str) -> dict[str, Any]:
    """Parse the flat ``key: value`` YAML of a ``map_server`` map.

    Values are numbers, booleans, strings (bare or quoted) and flat lists of
    those in brackets; ``#`` starts a comment. Nested YAML is rejected.

    Raises
    ------
    SceneError
        On a line that is not ``key: value``, a repeated key or a nested value;
        the field names the key (or ``line N``).
    """
    out: dict[str, Any] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#") or line in ("---", "..."):
            continue
        m = _KEY.match(line)
        if m is None or raw[:1].isspace():
            raise SceneError(f"line {number}", raw, "expected a flat 'key: value' line")
        key, value = m.group(1), _strip_comment(m.group(2).strip())
        if key in out:
            raise SceneError(key, value, f"repeated key (line {number})")
        if value.startswith("[") and value.endswith("]"):
            inner = value[1:-1].strip()
            out[key] = [_scalar(v.strip(), key) for v in inner.split(",")] if inner else []
        elif value == "":
            raise SceneError(key, None, f"missing value (line {number})")
        else:
            out[key] = _scalar(value, key)
    return out


# ------------------------------------------------------------------ fields


def _real(data: dict[str, Any], key: str) -> float:
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SceneError(key, value, "expected a finite number")
    return float(value)


def _fields(data: dict[str, Any]) -> dict[str, Any]:
    """Validated map fields: resolution, origin, negate, thresholds, mode."""
    allowed = set(_REQUIRED) | set(_DEFAULTS)
    for key in data:
        if key not in allowed:
            raise SceneError(key, data[key], f"unknown map key; allowed keys are {sorted(allowed)}")
    for key in _REQUIRED:
        if key not in data:
            raise SceneError(key, None, "missing required map key")
    merged = {**_DEFAULTS, **data}
    if not isinstance(merged["image"], str) or not merged["image"]:
        raise SceneError("image", merged["image"], "expected the image file name")
    resolution = _real(merged, "resolution")
    if resolution <= 0.0:
        raise SceneError("resolution", resolution, "must be positive (metres per cell)")
    origin = merged["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        # map_server reads origin[0..2] and fails on a shorter list: so do we.
        raise SceneError("origin", origin, "expected [x, y, yaw], three numbers as map_server reads it")
    for i, v in enumerate(origin):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise SceneError(f"origin[{i}]", v, "expected a finite number")
    if origin[2] != 0:
        raise SceneError("origin[2]", origin[2], "a rotated map (non-zero yaw) is not supported; rotate the image")
    negate = merged["negate"]
    if negate not in (0, 1) or isinstance(negate, float):
        raise SceneError("negate", negate, "expected 0 or 1")
    occ, free = _real(merged, "occupied_thresh"), _real(merged, "free_thresh")
    for key, value in (("occupied_thresh", occ), ("free_thresh", free)):
        if not 0.0 <= value <= 1.0:
            raise SceneError(key, value, "must lie in [0, 1]")
    if not free < occ:
        raise SceneError("free_thresh", free, f"thresholds out of order: must be below occupied_thresh = {occ}")
    mode = merged["mode"]
    if mode not in MAP_MODES:
        raise SceneError("mode", mode, f"unknown mode; expected one of {list(MAP_MODES)}")
    return {
        "image": merged["image"],
        "resolution": resolution,
        "origin": (float(origin[0]), float(origin[1])),
        "negate": bool(negate),
        "occupied_thresh": occ,
        "free_thresh": free,
        "mode": mode,
    }


# ------------------------------------------------------------------ image


def _read_pixels(path: Path) -> tuple[FloatArray, BoolArray]:
    """Colour mean (alpha excluded) and opacity of each pixel, image row 0 on top."""
    from PIL import Image, UnidentifiedImageError

    check_regular_file("image", path, "image file")
    try:
        with warnings.catch_warnings():
            # Our own limit is checked from the header below; Pillow's
            # warning would only repeat it, as a raw warning line.
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            im = Image.open(path)
    except Image.DecompressionBombError as e:
        reason = f"too large for a map: the limit is {MAX_MAP_CELLS:,} cells (Pillow: {e})"
        raise SceneError("image", str(path), reason) from None
    except FileNotFoundError:
        raise SceneError("image", str(path), "no such file") from None
    except (UnidentifiedImageError, OSError, ValueError) as e:
        raise SceneError("image", str(path), f"cannot read image: {e}") from e
    width, height = im.size
    if width * height > MAX_MAP_CELLS:
        im.close()
        reason = f"{width} x {height} = {width * height:,} pixels: too large for a map (the limit is {MAX_MAP_CELLS:,})"
        raise SceneError("image", str(path), reason)
    try:
        with im:
            im.load()
            if im.mode == "P":
                im = im.convert("RGBA")
            elif im.mode == "1":
                im = im.convert("L")
            if im.mode not in ("L", "LA", "RGB", "RGBA"):
                raise SceneError("image", str(path), f"unsupported image mode {im.mode!r}; use 8-bit grey or RGB(A)")
            pixels = np.asarray(im, dtype=np.float64)
            has_alpha = im.mode in ("LA", "RGBA")
    except FileNotFoundError:
        raise SceneError("image", str(path), "no such file") from None
    except (UnidentifiedImageError, OSError, ValueError) as e:
        raise SceneError("image", str(path), f"cannot read image: {e}") from e
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    colour = pixels[:, :, :-1] if has_alpha else pixels
    opaque = pixels[:, :, -1] >= 255.0 if has_alpha else np.ones((pixels.shape[0], pixels.shape[1]), dtype=bool)
    if pixels.shape[0] == 0 or pixels.shape[1] == 0:
        raise SceneError("image", str(path), "the image has no pixels")
    return colour.mean(axis=2), opaque


def classify(mean: FloatArray, opaque: BoolArray, fields: dict[str, Any]) -> NDArray[np.uint8]:
    """Cell classes (FREE, OCCUPIED, UNKNOWN) of the pixels by ``map_server``'s rules."""
    c = 255.0 - mean if fields["negate"] else mean
    cells = np.full(c.shape, OCCUPIED, dtype=np.uint8)
    if fields["mode"] == "raw":
        cells[c == 0.0] = FREE
        cells[c == 255.0] = UNKNOWN
        return cells
    p = (255.0 - c) / 255.0
    cells[p < fields["free_thresh"]] = FREE
    between = (p <= fields["occupied_thresh"]) & (p >= fields["free_thresh"])
    if fields["mode"] == "trinary":
        cells[between] = UNKNOWN
    else:
        # scale: an in-between probability stays occupied (it is not free);
        # map_server marks a transparent in-between pixel unknown.
        cells[between & ~opaque] = UNKNOWN
    return cells


def load_map(path: str | os.PathLike[str], unknown: str = "occupied") -> GridMap:
    """Read a ``map_server`` YAML file and its image.

    Parameters
    ----------
    path
        The map YAML; its ``image`` is relative to the YAML's directory.
    unknown
        ``"occupied"`` or ``"free"``: what unknown cells are.

    Raises
    ------
    SceneError
        Naming the key: a missing or unreadable file or image, an unknown or
        missing key, a non-positive resolution, a rotated origin, thresholds
        outside [0, 1] or out of order, an unknown mode.
    """
    p = Path(path)
    check_regular_file("map", p, "map file")
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SceneError("map", str(p), "no such map file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SceneError("map", str(p), f"cannot read the map file: {e}") from e
    try:
        fields = _fields(parse_map_yaml(text))
        mean, opaque = _read_pixels(p.parent / fields["image"])
    except SceneError as e:
        raise SceneError(f"map.{e.field}", e.value, e.reason, source=str(p)) from None
    cells = classify(mean, opaque, fields)[::-1, :]
    return GridMap(cells, fields["resolution"], fields["origin"], unknown=unknown, source=str(p.resolve()))
