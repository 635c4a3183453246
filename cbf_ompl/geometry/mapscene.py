r"""What a scene's ``map`` adds: the cover's barriers, a bucket index, grid tests.

A scene file may name a ROS ``map_server`` map (``map = "office.yaml"``,
relative to the scene file) in place of or beside ``obstacles``; ``bounds``
then defaults to the map's extent, and ``unknown = "free"`` makes unknown
cells free (they are blocked by default).

The free space of a map scene is the set of reference points that are
strictly outside every barrier (obstacles, the map's cover, bounds) *and*
whose robot disc touches no blocked cell. The second condition is implied
by the first for every point that a continuous barrier-safe path reaches
from a clear start (DEVELOPERS.md, "Map scenes"); checking it too keeps
samplers and OMPL's validity checker out of the pockets that the cover
leaves inside large blocked regions, where the barriers alone would call a
point free.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import SceneError
from .barriers import STRICT_FLOOR
from .shapes.ellipse import EllipseBarrier
from .gridcover import CoverIndex, GridCover, build_cover
from .gridmap import UNKNOWN_POLICIES, GridMap
from .mapfile import load_map

__all__ = [
    "MapFreeSpace",
    "map_from_keys",
    "map_keys",
]

BoolArray = NDArray[np.bool_]

# Bucket side of the cover index, in cover tiles: a bucket then lists a few
# dozen circles at most.
_BUCKET_TILES = 4.0


def map_from_keys(data: Mapping[str, Any], source: str | None) -> GridMap | None:
    """The grid named by a scene's ``map`` key (``None`` without one).

    Raises
    ------
    SceneError
        If ``map`` is not a string, ``unknown`` is not ``"occupied"`` or
        ``"free"`` or is given without a map, or the map does not load.
    """
    unknown = data.get("unknown", "occupied")
    if "map" not in data:
        if "unknown" in data:
            raise SceneError("unknown", unknown, "only meaningful with a map key")
        return None
    name = data["map"]
    if not isinstance(name, str) or not name:
        raise SceneError("map", name, "expected the path of a map_server YAML file")
    if unknown not in UNKNOWN_POLICIES:
        raise SceneError("unknown", unknown, f"expected one of {list(UNKNOWN_POLICIES)}")
    path = Path(name)
    if not path.is_absolute() and source is not None:
        path = Path(source).parent / path
    return load_map(path, unknown=unknown)


def map_keys(grid: GridMap | None) -> dict[str, str]:
    """The scene keys that name ``grid`` (absolute path), empty without a map."""
    if grid is None:
        return {}
    if not grid.source:
        raise SceneError("map", "(in memory)", "a grid built in memory has no map file to write")
    return {"map": grid.source, "unknown": grid.unknown}


class MapFreeSpace:
    """The cover of a scene's grid and the tests that use the grid itself.

    Parameters
    ----------
    grid
        The occupancy grid.
    robot_radius
        Robot radius :math:`r`.
    bounds
        The scene's bounds; when they reach outside the grid, blocked cells
        on the grid's edge join the boundary cells.
    """

    def __init__(self, grid: GridMap, robot_radius: float, bounds: tuple[tuple[float, float], ...]) -> None:
        (gx0, gx1), (gy0, gy1) = grid.extent
        (bx0, bx1), (by0, by1) = bounds
        self.ring = not (gx0 <= bx0 and bx1 <= gx1 and gy0 <= by0 and by1 <= gy1)
        self.grid = grid
        self.robot_radius = float(robot_radius)
        self.cover: GridCover = build_cover(grid, ring=self.ring)
        self.sure: tuple[BoolArray, BoolArray] = grid.sure_masks(self.robot_radius)
        tile = max(float(self.cover.radii.max(initial=grid.resolution)), grid.resolution)
        self.index = CoverIndex(self.cover.centers, self.cover.radii + self.robot_radius, _BUCKET_TILES * tile)
        self._local: dict[tuple[int, int], list[Any]] = {}
        self._first_cover = 0

    def points_clear(self, points: ArrayLike) -> BoolArray:
        """Whether the robot disc at each point touches no blocked cell."""
        return self.grid.points_clear(points, self.robot_radius, self.sure)

    def obstacles_safe(self, barrier: EllipseBarrier, points: ArrayLike) -> BoolArray:
        """Whether each point is strictly outside every obstacle and cover barrier, shape ``(N,)``.

        The same decision as ``barrier.compute_barrier(points) > STRICT_FLOOR``
        for all barriers, evaluating per bucket only the barriers listed there.
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        out = np.isfinite(pts).all(axis=1)
        n_obstacles = barrier.num_barriers - len(self.cover)
        keys = np.floor(pts[out] / self.index.bucket).astype(np.int64)
        where = np.flatnonzero(out)
        uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
        order = np.argsort(inverse.ravel(), kind="stable")
        splits = np.cumsum(np.bincount(inverse.ravel(), minlength=len(uniq)))[:-1]
        for key, group in zip(uniq, np.split(where[order], splits)):
            near = list(range(n_obstacles)) + [n_obstacles + k for k in self.index.in_bucket((int(key[0]), int(key[1])))]
            if near:
                h = barrier.compute_barrier(pts[group], np.asarray(near, dtype=np.int64))
                out[group] = (h > STRICT_FLOOR).all(axis=1)
        return out

    def segments_clear(self, p0: ArrayLike, p1: ArrayLike) -> BoolArray:
        """Whether the robot disc swept along each segment ``p0[i] -> p1[i]`` touches no blocked cell."""
        a = np.asarray(p0, dtype=float).reshape(-1, 2)
        b = np.asarray(p1, dtype=float).reshape(-1, 2)
        r = self.robot_radius
        return np.array([self.grid.segment_clearance(u, v, r) > 0.0 for u, v in zip(a, b)], dtype=bool)

    def barrier_indices_near(self, n_obstacles: int, box: tuple[float, float, float, float]) -> list[int]:
        """Indices into the scene's obstacle barrier that can matter in ``box`` (x_lo, x_hi, y_lo, y_hi).

        The scene's own obstacles (the first ``n_obstacles``) always; cover
        circles from :class:`~cbf_ompl.geometry.gridcover.CoverIndex`.
        """
        return list(range(n_obstacles)) + [n_obstacles + k for k in self.index.in_box(*box)]

    def is_free_xy(self, barrier: EllipseBarrier, x: float, y: float) -> bool:
        """Scalar free-space test of an in-bounds point: barriers near it, then the grid.

        Agrees exactly with the scene's :meth:`~cbf_ompl.geometry.scene.Scene.is_free`:
        the barriers skipped are those the index proves to exceed the strict
        floor, and the others are evaluated by :meth:`EllipseBarrier.value_at`.
        """
        key = self.index.key(x, y)
        coeffs = self._local.get(key)
        if coeffs is None:
            n_obstacles = barrier.num_barriers - len(self.cover)
            near = list(range(n_obstacles)) + [n_obstacles + k for k in self.index.in_bucket(key)]
            coeffs = barrier.coefficients(near)
            self._local[key] = coeffs
        if not barrier.value_at(x, y, coeffs) > STRICT_FLOOR:
            return False
        grid = self.grid
        s = grid.resolution
        col = math.floor((x - grid.origin[0]) / s)
        row = math.floor((y - grid.origin[1]) / s)
        rows, cols = grid.shape
        if 0 <= row < rows and 0 <= col < cols:
            if self.sure[0][row, col]:
                return True
            if self.sure[1][row, col]:
                return False
        return grid.point_clear(x, y, self.robot_radius)

    def check_point(
        self, field: str, value: Any, point: tuple[float, float], n_obstacles: int, barrier: EllipseBarrier
    ) -> None:
        """Raise a one-line :class:`SceneError` on ``field`` if ``point`` is not clear of the map.

        Raises
        ------
        SceneError
            When the robot disc at ``point`` touches a blocked cell, or the
            point lies inside the cover (a circle's over-approximation).
        """
        r = self.robot_radius
        if not bool(self.points_clear(np.array([point]))[0]):
            grid = self.grid
            col, row = (int(v) for v in grid.cell_of(np.array(point[0]), np.array(point[1])))
            what = "unknown or occupied" if grid.unknown == "occupied" else "occupied"
            reason = (
                f"position {list(point)} is on or within robot_radius = {r} of a blocked ({what}) map cell"
                f" (cell column {col}, row {row} of {grid.source or 'the map'})"
            )
            raise SceneError(field, value, reason)
        h = barrier.compute_barrier(np.asarray(point, dtype=float))[0, n_obstacles:]
        if h.size and float(h.min()) <= STRICT_FLOOR:
            k = int(np.argmin(h))
            c = self.cover.centers[k]
            reason = (
                f"position {list(point)} is clear of the map cells but inside the map's barrier cover"
                f" (circle {k} at [{c[0]:.3f}, {c[1]:.3f}], radius {self.cover.radii[k] + r:.3f}); move it"
                " a little farther from the walls"
            )
            raise SceneError(field, value, reason)
