r"""A sound cover of an occupancy grid by circle barriers, and its quality.

The blocked cells :math:`B` of a :class:`~cbf_ompl.geometry.gridmap.GridMap` must be
kept at distance more than the robot radius :math:`r` from the robot's
reference point. The cover drops every blocked cell that cannot be reached
first (the *interior*), groups the rest (the *boundary cells*) into square
tiles of ``tile`` cells, and gives each non-empty tile one circle: centred on
the bounding box of the tile's boundary cells, with radius the box's half
diagonal :math:`R_0`. The scene inflates it by :math:`r`, so its barrier's
unsafe set is the disc of radius :math:`R_0 + r`, which contains every one of
those cells' squares inflated by :math:`r`. DEVELOPERS.md ("Map scenes")
proves that this is enough: a continuous path of the reference point that
starts clear of :math:`B \oplus D_r` and stays strictly outside the cover
stays clear of :math:`B \oplus D_r`.

A blocked cell is a *boundary cell* when it shares a point (edge or corner)
with a free cell, or, when the workspace bounds reach outside the grid, when
it lies on the grid's outer ring.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from .gridmap import GridMap

__all__ = [
    "CoverIndex",
    "CoverQuality",
    "GridCover",
    "boundary_cells",
    "build_cover",
    "cover_quality",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Default tile side of the cover [m]: a wall tile's circle then bulges at
#: most about 0.1 m beyond the wall.
DEFAULT_TILE = 0.2
# The circles' radii are padded by this relative amount, far above the
# rounding of the centre and radius (a few ulp) and far below a cell.
_RADIUS_PAD = 1e-12


def boundary_cells(grid: GridMap, ring: bool) -> BoolArray:
    """Blocked cells that share a point with a free cell (and the outer ring if ``ring``)."""
    blocked = grid.blocked
    free = ~blocked
    # 8-neighbour dilation of the free cells: rows, then columns.
    grown = free.copy()
    grown[1:, :] |= free[:-1, :]
    grown[:-1, :] |= free[1:, :]
    near_free = grown.copy()
    near_free[:, 1:] |= grown[:, :-1]
    near_free[:, :-1] |= grown[:, 1:]
    out = blocked & near_free
    if ring:
        edge = np.zeros_like(blocked)
        edge[0, :] = edge[-1, :] = True
        edge[:, 0] = edge[:, -1] = True
        out |= blocked & edge
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class GridCover:
    """Circles (before inflation) covering a grid's boundary cells.

    Attributes
    ----------
    centers
        ``(K, 2)`` circle centres [m].
    radii
        ``(K,)`` radii :math:`R_0` [m], before inflation by the robot radius.
    boundary
        Number of boundary cells covered.
    blocked
        Number of blocked cells in the grid.
    """

    centers: FloatArray
    radii: FloatArray
    boundary: int
    blocked: int

    def __len__(self) -> int:
        return len(self.radii)


def build_cover(grid: GridMap, ring: bool = False, tile: float = DEFAULT_TILE) -> GridCover:
    """Cover the boundary cells of ``grid`` tile by tile with circles.

    Parameters
    ----------
    grid
        The occupancy grid.
    ring
        Count blocked cells on the grid's outer ring as boundary cells (needed
        when the workspace bounds reach outside the grid).
    tile
        Tile side [m]; at least one cell.

    Returns
    -------
    GridCover
        One circle per tile holding a boundary cell: the circumcircle of the
        bounding box :math:`[x_0, x_1] \\times [y_0, y_1]` of the tile's
        boundary cells, centre :math:`((x_0 + x_1)/2, (y_0 + y_1)/2)`, radius
        :math:`\\tfrac12 \\mathrm{hypot}(x_1 - x_0, y_1 - y_0)` (padded by a
        relative 1e-12).
    """
    mask = boundary_cells(grid, ring)
    k = max(1, int(round(tile / grid.resolution)))
    rows, cols = mask.shape
    tr, tc = -(-rows // k), -(-cols // k)
    padded = np.zeros((tr * k, tc * k), dtype=bool)
    padded[:rows, :cols] = mask
    tiles = padded.reshape(tr, k, tc, k)
    row_any = tiles.any(axis=3)  # (tr, k, tc): a boundary cell in this row of the tile
    col_any = tiles.any(axis=1)  # (tr, tc, k)
    has = row_any.any(axis=1)  # (tr, tc)
    r_lo = row_any.argmax(axis=1)
    r_hi = k - 1 - row_any[:, ::-1, :].argmax(axis=1)
    c_lo = col_any.argmax(axis=2)
    c_hi = k - 1 - col_any[:, :, ::-1].argmax(axis=2)
    ti, tj = np.nonzero(has)
    row0 = ti * k + r_lo[ti, tj]
    row1 = ti * k + r_hi[ti, tj] + 1
    col0 = tj * k + c_lo[ti, tj]
    col1 = tj * k + c_hi[ti, tj] + 1
    # Cell edges through GridMap.cell_edges' expression (origin + index * s).
    ox, oy = grid.origin
    s = grid.resolution
    x0, x1 = ox + col0.astype(np.float64) * s, ox + col1.astype(np.float64) * s
    y0, y1 = oy + row0.astype(np.float64) * s, oy + row1.astype(np.float64) * s
    centers = np.column_stack([0.5 * (x0 + x1), 0.5 * (y0 + y1)])
    # The farthest corner from the (rounded) centre bounds the radius.
    half = np.maximum.reduce(
        [np.hypot(cx - centers[:, 0], cy - centers[:, 1]) for cx in (x0, x1) for cy in (y0, y1)]
    )
    radii = half * (1.0 + _RADIUS_PAD)
    return GridCover(centers, radii, int(mask.sum()), int(grid.blocked.sum()))


# ------------------------------------------------------------------ index


class CoverIndex:
    """Which circles can reach each square bucket of the plane.

    Circle :math:`k` (inflated radius :math:`R_k`) is listed in every bucket
    that its bounding square, widened by a relative 1e-6, meets. A point of a
    bucket is then farther than :math:`R_k (1 + 10^{-6})` from every circle
    not listed, so those circles' barrier values there exceed
    :math:`(1 + 10^{-6})^2 - 1 > 10^{-9}` = ``STRICT_FLOOR``: skipping them
    cannot change any strict safety decision.

    Parameters
    ----------
    centers, radii
        Circles (inflated radii).
    bucket
        Bucket side [m].
    """

    def __init__(self, centers: FloatArray, radii: FloatArray, bucket: float) -> None:
        self.bucket = float(bucket)
        self.buckets: dict[tuple[int, int], list[int]] = {}
        reach = radii * (1.0 + 1e-6) + 1e-9
        lo = np.floor((centers - reach[:, None]) / self.bucket).astype(np.int64)
        hi = np.floor((centers + reach[:, None]) / self.bucket).astype(np.int64)
        for k in range(len(radii)):
            for bx in range(int(lo[k, 0]), int(hi[k, 0]) + 1):
                for by in range(int(lo[k, 1]), int(hi[k, 1]) + 1):
                    self.buckets.setdefault((bx, by), []).append(k)

    def key(self, x: float, y: float) -> tuple[int, int]:
        """Bucket of a point."""
        return (math.floor(x / self.bucket), math.floor(y / self.bucket))

    def in_bucket(self, key: tuple[int, int]) -> list[int]:
        """Indices of the circles listed in one bucket."""
        return list(self.buckets.get(key, ()))

    def in_box(self, x_lo: float, x_hi: float, y_lo: float, y_hi: float) -> list[int]:
        """Sorted indices of the circles listed in any bucket meeting the box."""
        (bx0, by0), (bx1, by1) = self.key(x_lo, y_lo), self.key(x_hi, y_hi)
        found: set[int] = set()
        for bx in range(bx0, bx1 + 1):
            for by in range(by0, by1 + 1):
                found.update(self.buckets.get((bx, by), ()))
        return sorted(found)


# ------------------------------------------------------------------ quality


@dataclasses.dataclass(frozen=True)
class CoverQuality:
    """How far a cover over-approximates the inflated blocked cells.

    Attributes
    ----------
    circles
        Number of cover circles.
    boundary_cells, blocked_cells
        Boundary cells covered; blocked cells in the grid.
    added_area
        Area [m^2] inside the inflated circles but farther than the robot
        radius from every blocked cell (estimated on a lattice of ``step``).
    inflated_area
        Area [m^2] within the robot radius of a blocked cell, on the same lattice.
    max_distance
        Largest distance [m] from a lattice point inside the cover to the
        inflated blocked cells.
    uncovered
        Lattice points within the robot radius of a *boundary* cell that no
        circle covers (must be 0).
    step
        Lattice spacing [m].
    """

    circles: int
    boundary_cells: int
    blocked_cells: int
    added_area: float
    inflated_area: float
    max_distance: float
    uncovered: int
    step: float


def cover_quality(
    grid: GridMap, cover: GridCover, robot_radius: float, bounds: tuple[tuple[float, float], tuple[float, float]],
    step: float | None = None, ring: bool = False,
) -> CoverQuality:
    """Measure a cover on a lattice of spacing ``step`` (default: a quarter cell) over ``bounds``."""
    step = grid.resolution / 4.0 if step is None else float(step)
    (x_lo, x_hi), (y_lo, y_hi) = bounds
    xs = np.arange(x_lo + 0.5 * step, x_hi, step)
    ys = np.arange(y_lo + 0.5 * step, y_hi, step)
    inside = np.zeros((len(ys), len(xs)), dtype=bool)
    for (cx, cy), r0 in zip(cover.centers, cover.radii):
        R = r0 + robot_radius
        i0, i1 = np.searchsorted(xs, [cx - R, cx + R])
        j0, j1 = np.searchsorted(ys, [cy - R, cy + R])
        if i0 >= i1 or j0 >= j1:
            continue
        dx = xs[i0:i1] - cx
        dy = ys[j0:j1] - cy
        inside[j0:j1, i0:i1] |= dy[:, None] ** 2 + dx[None, :] ** 2 <= R * R
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    cov = inside.ravel()
    near_blocked = grid.points_distance(pts, robot_radius) <= robot_radius
    near_boundary = grid.points_distance(pts, robot_radius, boundary_cells(grid, ring)) <= robot_radius
    added = cov & ~near_blocked
    far = grid.points_distance(pts[added], robot_radius + 4.0 * float(cover.radii.max(initial=0.0)))
    cell_area = step * step
    return CoverQuality(
        circles=len(cover),
        boundary_cells=cover.boundary,
        blocked_cells=cover.blocked,
        added_area=float(added.sum() * cell_area),
        inflated_area=float(near_blocked.sum() * cell_area),
        max_distance=float(far.max() - robot_radius) if far.size else 0.0,
        uncovered=int((near_boundary & ~cov).sum()),
        step=step,
    )
