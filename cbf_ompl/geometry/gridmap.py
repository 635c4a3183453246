r"""Occupancy grids: cell classes, cell geometry, exact distances to cells.

Cell geometry: column :math:`i` and row :math:`j` counted from the *bottom*
is the closed square
:math:`[o_x + i s, o_x + (i+1) s] \times [o_y + j s, o_y + (j+1) s]`.
A cell is *blocked* when it is occupied, or unknown and the scene does not
say ``unknown = "free"``. A robot disc of radius :math:`r` at :math:`p`
touches the grid when some blocked closed square lies within distance
:math:`r` of :math:`p`; :meth:`GridMap.points_clear` decides that exactly
(up to the rounding of the cell edges), and :mod:`cbf_ompl.geometry.gridcover` builds
barriers whose unsafe sets contain every such :math:`p`. Files are read by
:mod:`cbf_ompl.geometry.mapfile`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import SceneError

__all__ = [
    "FREE",
    "MAX_MAP_CELLS",
    "OCCUPIED",
    "UNKNOWN",
    "UNKNOWN_POLICIES",
    "GridMap",
    "box_distance",
    "segment_box_distance",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Cell classes of :attr:`GridMap.cells`.
FREE, OCCUPIED, UNKNOWN = 0, 1, 2
#: Values of the scene key ``unknown``.
UNKNOWN_POLICIES = ("occupied", "free")
#: Most cells a map scene may have (image pixels, plus the unknown cells
#: that pad the grid to bounds beyond it). Below Pillow's own decompression
#: bomb warning (``PIL.Image.MAX_IMAGE_PIXELS``, 89,478,485 pixels), so a
#: map never meets it. Loading time and memory grow with the cells (the
#: cover and the grid masks), so the cap keeps a load within minutes; the
#: measured cost of a large map is in docs/inputs.md ("Map files").
MAX_MAP_CELLS = 64_000_000

# Relative slack of the sure-free kernel: offsets whose gap is within it of r
# count as near, so a rounding error in a cell index cannot make a point look
# sure-free.
_GAP_SLACK = 1e-9


# ------------------------------------------------------------------ grid


@dataclasses.dataclass(frozen=True, eq=False)
class GridMap:
    """An occupancy grid: cell classes, resolution and origin.

    Parameters
    ----------
    cells
        ``(rows, cols)`` array of FREE, OCCUPIED, UNKNOWN; row 0 is the
        lowest ``y`` (the image's bottom row).
    resolution
        Cell side :math:`s` [m], positive.
    origin
        ``(x, y)`` of the lower-left corner of cell ``(0, 0)``.
    unknown
        ``"occupied"`` (default) or ``"free"``: what unknown cells are.
    source
        The map YAML file, if any (written back by :meth:`Scene.to_dict`).
    """

    cells: NDArray[np.uint8]
    resolution: float
    origin: tuple[float, float]
    unknown: str = "occupied"
    source: str = ""
    blocked: BoolArray = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        cells = np.ascontiguousarray(self.cells, dtype=np.uint8)
        if cells.ndim != 2 or cells.size == 0:
            raise SceneError("map", list(cells.shape), "expected a non-empty 2-D grid of cells")
        if self.unknown not in UNKNOWN_POLICIES:
            raise SceneError("unknown", self.unknown, f"expected one of {list(UNKNOWN_POLICIES)}")
        if not (math.isfinite(self.resolution) and self.resolution > 0.0):
            raise SceneError("resolution", self.resolution, "must be positive (metres per cell)")
        blocked = (cells == OCCUPIED) | ((cells == UNKNOWN) & (self.unknown == "occupied"))
        cells.setflags(write=False)
        blocked.setflags(write=False)
        object.__setattr__(self, "cells", cells)
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))
        object.__setattr__(self, "blocked", blocked)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GridMap):
            return NotImplemented
        same = (self.resolution, self.origin, self.unknown, self.source) == (
            other.resolution, other.origin, other.unknown, other.source
        )
        return same and np.array_equal(self.cells, other.cells)

    def __hash__(self) -> int:
        return hash((self.shape, self.resolution, self.origin, self.unknown, self.source))

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return (int(self.cells.shape[0]), int(self.cells.shape[1]))

    @property
    def extent(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """``((x_lo, x_hi), (y_lo, y_hi))`` of the whole grid."""
        rows, cols = self.shape
        ox, oy = self.origin
        s = self.resolution
        return ((ox, ox + cols * s), (oy, oy + rows * s))

    def cell_edges(self, axis: int, lo: int, hi: int) -> FloatArray:
        """Edges ``o + k s`` for ``k = lo .. hi`` along ``axis`` (0: x, 1: y).

        Every geometric test in the package computes cell edges through this
        one expression, so they all agree on the cells.
        """
        return self.origin[axis] + np.arange(lo, hi + 1, dtype=np.float64) * self.resolution

    def cell_of(self, x: FloatArray, y: FloatArray) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Column and row of the cells containing the points (may lie outside the grid)."""
        s = self.resolution
        col = np.floor((np.asarray(x, dtype=float) - self.origin[0]) / s).astype(np.int64)
        row = np.floor((np.asarray(y, dtype=float) - self.origin[1]) / s).astype(np.int64)
        return col, row

    def padded_to(self, bounds: tuple[tuple[float, float], tuple[float, float]]) -> GridMap:
        """This grid grown by whole UNKNOWN cells until it covers ``bounds`` (itself if it does).

        Off the map, ``map_server`` knows nothing: the space there is
        unknown, blocked unless the scene says ``unknown = "free"``.

        Raises
        ------
        SceneError
            On field ``"bounds"`` if the grown grid would exceed :data:`MAX_MAP_CELLS`.
        """
        (gx0, gx1), (gy0, gy1) = self.extent
        (bx0, bx1), (by0, by1) = bounds
        s = self.resolution
        left = max(0, math.ceil((gx0 - bx0) / s))
        right = max(0, math.ceil((bx1 - gx1) / s))
        below = max(0, math.ceil((gy0 - by0) / s))
        above = max(0, math.ceil((by1 - gy1) / s))
        if not (left or right or below or above):
            return self
        rows, cols = self.shape
        total = (rows + below + above) * (cols + left + right)
        if total > MAX_MAP_CELLS:
            reason = (
                f"reach beyond the map {_plain_extent(self.extent)}: the grid padded with unknown cells to"
                f" them would have {total:,} cells, more than the limit of {MAX_MAP_CELLS:,}"
            )
            raise SceneError("bounds", [list(bounds[0]), list(bounds[1])], reason)
        cells = np.pad(self.cells, ((below, above), (left, right)), constant_values=UNKNOWN)
        origin = (self.origin[0] - left * s, self.origin[1] - below * s)
        return GridMap(cells, s, origin, unknown=self.unknown, source=self.source)

    def near_offsets(self, radius: float) -> list[tuple[int, int]]:
        """Offsets ``(drow, dcol)`` of the cells whose squares come within ``radius`` of a cell.

        The gap between two closed cells ``di, dj`` apart is
        :math:`s\\,\\mathrm{hypot}(\\max(|di|-1, 0), \\max(|dj|-1, 0))`.
        """
        s = self.resolution
        k = int(math.ceil(radius / s)) + 1
        out = []
        for di in range(-k, k + 1):
            for dj in range(-k, k + 1):
                gap = s * math.hypot(max(abs(di) - 1, 0), max(abs(dj) - 1, 0))
                if gap <= radius * (1.0 + _GAP_SLACK) + _GAP_SLACK * s:
                    out.append((di, dj))
        return out

    def inside_offsets(self, radius: float) -> list[tuple[int, int]]:
        r"""Offsets ``(drow, dcol)`` of the cells ``c`` whose every point lies within ``radius`` of a cell.

        The farthest point of a cell from a cell ``di, dj`` away is
        :math:`s\,\mathrm{hypot}(di, dj)` from it; a relative 1e-9 is kept
        in hand so that rounding cannot matter.
        """
        s = self.resolution
        k = int(math.floor(radius / s))
        return [
            (di, dj)
            for di in range(-k, k + 1)
            for dj in range(-k, k + 1)
            if s * math.hypot(di, dj) <= radius * (1.0 - _GAP_SLACK)
        ]

    def dilate(self, mask: BoolArray, radius: float, offsets: list[tuple[int, int]] | None = None) -> BoolArray:
        """Cells within ``radius`` of a ``mask`` cell (gap between the closed squares), or at ``offsets``."""
        rows, cols = mask.shape
        out = np.zeros_like(mask)
        by_row: dict[int, int] = {}
        for di, dj in self.near_offsets(radius) if offsets is None else offsets:
            by_row[di] = max(by_row.get(di, 0), abs(dj))
        # Horizontal running OR of each width once, then vertical shifts.
        cum = np.zeros((rows, cols + 1), dtype=np.int32)
        np.cumsum(mask, axis=1, out=cum[:, 1:])
        widened: dict[int, BoolArray] = {}
        for w in set(by_row.values()):
            lo = np.clip(np.arange(cols) - w, 0, cols)
            hi = np.clip(np.arange(cols) + w + 1, 0, cols)
            widened[w] = (cum[:, hi] - cum[:, lo]) > 0
        for di, w in by_row.items():
            src = widened[w]
            if di >= 0:
                out[di:, :] |= src[: rows - di, :]
            else:
                out[:di, :] |= src[-di:, :]
        return out

    def points_clear(
        self, points: ArrayLike, radius: float, sure: tuple[BoolArray, BoolArray] | None = None
    ) -> BoolArray:
        """Whether no blocked cell lies within ``radius`` of each point, shape ``(N,)``.

        Exact disc-versus-square test (:func:`box_distance` > ``radius`` for
        every blocked cell); points outside the grid see only the cells of the
        grid; a non-finite point is not clear. ``sure`` = (sure free, sure
        blocked) cell masks from :meth:`sure_masks` decide most points at once.
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        out = np.isfinite(pts).all(axis=1)
        todo = out.copy()
        if sure is not None:
            rows, cols = self.shape
            col, row = self.cell_of(np.where(out, pts[:, 0], self.origin[0]), np.where(out, pts[:, 1], self.origin[1]))
            inside = (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
            ri, ci = np.clip(row, 0, rows - 1), np.clip(col, 0, cols - 1)
            blocked = inside & sure[1][ri, ci]
            out &= ~blocked
            todo &= ~(inside & sure[0][ri, ci]) & ~blocked
        if len(pts) == 1 and todo[0]:
            out[0] = self.point_clear(float(pts[0, 0]), float(pts[0, 1]), radius)
        elif todo.any():
            out[todo] = self.points_distance(pts[todo], radius) > radius
        return out

    def sure_masks(self, radius: float) -> tuple[BoolArray, BoolArray]:
        """Cells all of whose points are clear (no blocked cell within ``radius``), and none of whose are."""
        free = ~self.dilate(self.blocked, radius)
        blocked = self.dilate(self.blocked, radius, self.inside_offsets(radius)) | self.blocked
        return free, blocked

    def points_distance(self, points: ArrayLike, radius: float, mask: BoolArray | None = None) -> FloatArray:
        """Exact distance from each finite point to the nearest ``mask`` cell (default: blocked).

        ``inf`` where no such cell lies within ``radius``. Vectorised over the
        points, looping over the cell offsets of :meth:`near_offsets`.
        """
        mask = self.blocked if mask is None else mask
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        rows, cols = self.shape
        col, row = self.cell_of(pts[:, 0], pts[:, 1])
        best = np.full(len(pts), np.inf)
        s = self.resolution
        ox, oy = self.origin
        for di, dj in self.near_offsets(radius):
            r_, c_ = row + di, col + dj
            ok = (r_ >= 0) & (r_ < rows) & (c_ >= 0) & (c_ < cols)
            ok[ok] = mask[r_[ok], c_[ok]]
            if not ok.any():
                continue
            ck, rk = c_[ok].astype(np.float64), r_[ok].astype(np.float64)
            d = box_distance(pts[ok, 0], pts[ok, 1], ox + ck * s, ox + (ck + 1.0) * s, oy + rk * s, oy + (rk + 1.0) * s)
            best[ok] = np.minimum(best[ok], d)
        return best

    def _window(self, x_lo: float, x_hi: float, y_lo: float, y_hi: float) -> tuple[int, int, int, int] | None:
        """Index range (c0, c1, r0, r1), ends exclusive, of the cells meeting a box; padded by one."""
        rows, cols = self.shape
        (c0, c1), (r0, r1) = self.cell_of(np.array([x_lo, x_hi]), np.array([y_lo, y_hi]))
        c0, r0 = max(int(c0) - 1, 0), max(int(r0) - 1, 0)
        c1, r1 = min(int(c1) + 2, cols), min(int(r1) + 2, rows)
        if c0 >= c1 or r0 >= r1:
            return None
        return c0, c1, r0, r1

    def point_clear(self, x: float, y: float, radius: float) -> bool:
        """Scalar :meth:`points_clear` of one finite point (a window of cells, no sure masks)."""
        win = self._window(x - radius, x + radius, y - radius, y + radius)
        if win is None:
            return True
        c0, c1, r0, r1 = win
        rr, cc = np.nonzero(self.blocked[r0:r1, c0:c1])
        if rr.size == 0:
            return True
        xe, ye = self.cell_edges(0, c0, c1), self.cell_edges(1, r0, r1)
        d = box_distance(np.float64(x), np.float64(y), xe[cc], xe[cc + 1], ye[rr], ye[rr + 1])
        return not bool((d <= radius).any())

    def segment_clearance(self, p0: ArrayLike, p1: ArrayLike, radius: float) -> float:
        """Smallest distance from the segment to a blocked cell, minus ``radius``.

        Positive: the disc of ``radius`` swept along the segment touches no
        blocked cell. ``inf`` when no blocked cell lies near the segment.
        """
        a = np.asarray(p0, dtype=float)
        b = np.asarray(p1, dtype=float)
        if not (np.isfinite(a).all() and np.isfinite(b).all()):
            return -math.inf
        pad = radius + self.resolution
        win = self._window(min(a[0], b[0]) - pad, max(a[0], b[0]) + pad, min(a[1], b[1]) - pad, max(a[1], b[1]) + pad)
        if win is None:
            return math.inf
        c0, c1, r0, r1 = win
        rr, cc = np.nonzero(self.blocked[r0:r1, c0:c1])
        if rr.size == 0:
            return math.inf
        xe, ye = self.cell_edges(0, c0, c1), self.cell_edges(1, r0, r1)
        boxes = np.stack([xe[cc], xe[cc + 1], ye[rr], ye[rr + 1]], axis=1)
        return float(segment_box_distance(a, b, boxes).min()) - radius


def _plain_extent(extent: tuple[tuple[float, float], tuple[float, float]]) -> list[list[float]]:
    """An extent as nested lists, for messages."""
    return [list(extent[0]), list(extent[1])]


def box_distance(px: Any, py: Any, x0: Any, x1: Any, y0: Any, y1: Any) -> Any:
    r"""Euclidean distance from points to closed boxes ``[x0, x1] x [y0, y1]`` (broadcast).

    :math:`\mathrm{hypot}(\max(x_0 - p_x, 0, p_x - x_1), \max(y_0 - p_y, 0, p_y - y_1))`,
    zero inside. The one point-to-cell distance of the package.
    """
    dx = np.maximum(np.maximum(x0 - px, 0.0), px - x1)
    dy = np.maximum(np.maximum(y0 - py, 0.0), py - y1)
    return np.hypot(dx, dy)


def segment_box_distance(p0: FloatArray, p1: FloatArray, boxes: FloatArray) -> FloatArray:
    """Euclidean distance from the segment ``p0 -> p1`` to each closed box, shape ``(K,)``.

    ``boxes`` rows are ``(x0, x1, y0, y1)``. Zero when the segment meets the
    box (slab test); otherwise the distance between two disjoint convex
    polygons is attained at a vertex of one of them, so it is the smallest of
    the end points' distances to the box and the corners' distances to the
    segment.
    """
    x0, x1, y0, y1 = boxes.T
    d = p1 - p0
    t_lo = np.zeros(len(boxes))
    t_hi = np.ones(len(boxes))
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis, (lo, hi) in enumerate(((x0, x1), (y0, y1))):
            if d[axis] == 0.0:
                outside = (p0[axis] < lo) | (p0[axis] > hi)
                t_hi = np.where(outside, -1.0, t_hi)
            else:
                ta = (lo - p0[axis]) / d[axis]
                tb = (hi - p0[axis]) / d[axis]
                t_lo = np.maximum(t_lo, np.minimum(ta, tb))
                t_hi = np.minimum(t_hi, np.maximum(ta, tb))
    meets = t_lo <= t_hi

    best = np.minimum(box_distance(p0[0], p0[1], x0, x1, y0, y1), box_distance(p1[0], p1[1], x0, x1, y0, y1))
    dd = float(d @ d)
    for cx, cy in ((x0, y0), (x0, y1), (x1, y0), (x1, y1)):
        t = np.clip(((cx - p0[0]) * d[0] + (cy - p0[1]) * d[1]) / dd, 0.0, 1.0) if dd > 0.0 else 0.0
        best = np.minimum(best, np.hypot(p0[0] + t * d[0] - cx, p0[1] + t * d[1] - cy))
    return np.where(meets, 0.0, best)


