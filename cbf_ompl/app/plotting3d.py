"""Figures of 3-D scenes: an mplot3d view beside a top view (x-y projection).

Every obstacle is drawn by its own shape module: ``shape.surface(num)``
gives either the mesh arrays ``(X, Y, Z)`` that ``Axes3D.plot_surface``
takes or a ``(F, V, 3)`` array of planar faces (a box); this module knows
no shape by name. The bare shapes are drawn (light, translucent, coloured
by the height of their centre so that the top view and the 3-D view can be
matched); the robot radius is stated in the title rather than drawn as a
second, inflated surface, which would hide the tree.

The top view is each obstacle's shadow on the x-y plane (the convex hull of
its mesh: every built-in 3-D shape is convex) in the same colours, with the
path and the tree projected.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..geometry.scene import Scene

__all__ = [
    "convex_hull_xy",
    "draw_scene_3d",
    "draw_top_view",
    "draw_tree_and_path_3d",
    "height_colorbar",
    "scene_panels",
    "shape_mesh_points",
    "top_view",
]

FloatArray = NDArray[np.float64]

# Mesh resolution of curved surfaces (points per parameter direction).
SURFACE_POINTS = 24
# Obstacles' translucency in the 3-D view (the tree and path must show through).
_SURFACE_ALPHA = 0.22
_SHADOW_ALPHA = 0.45
_CMAP = "viridis"
# The top view looks down the z axis: it shows the x and y coordinates.
_TOP_VIEW_AXES = (0, 1)


def _height_colours(scene: Scene) -> list[Any]:
    """One colour per obstacle from the height of its centre (shared by both views)."""
    from matplotlib import colormaps

    cmap = colormaps[_CMAP]
    z_lo, z_hi = scene.bounds[2]
    span = max(z_hi - z_lo, 1e-12)
    # Keep away from the map's ends: the darkest purple hides the tree, the yellow the goal.
    return [cmap(0.15 + 0.7 * min(max((ob.center[2] - z_lo) / span, 0.0), 1.0)) for ob in scene.obstacles]


def _mesh(shape: Any, num: int) -> tuple[str, Any]:
    """``("faces", (F, V, 3))`` or ``("grid", (X, Y, Z))`` from ``shape.surface(num)``."""
    mesh = shape.surface(num)
    if isinstance(mesh, np.ndarray) and mesh.ndim == 3 and mesh.shape[-1] == 3:
        return "faces", np.asarray(mesh, dtype=float)
    x, y, z = (np.asarray(a, dtype=float) for a in mesh)
    return "grid", (x, y, z)


def shape_mesh_points(shape: Any, num: int = SURFACE_POINTS) -> FloatArray:
    """Every vertex of the shape's drawing mesh, shape ``(M, 3)``."""
    kind, mesh = _mesh(shape, num)
    if kind == "faces":
        return mesh.reshape(-1, 3)
    return np.column_stack([a.ravel() for a in mesh])


def top_view(points: ArrayLike) -> FloatArray:
    """The top view's projection of 3-D ``points`` (``(3,)`` or ``(N, 3)``): their x and y, ``(2,)`` or ``(N, 2)``."""
    return np.asarray(points, dtype=float)[..., _TOP_VIEW_AXES]


def _turn(a: FloatArray, b: FloatArray, c: FloatArray) -> float:
    """Twice the signed area of the triangle ``a, b, c`` (positive: a left turn)."""
    return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


def convex_hull_xy(points: ArrayLike) -> FloatArray:
    """Counter-clockwise convex hull of the x-y columns of ``points`` (Andrew's monotone chain), ``(H, 2)``."""
    pts = np.unique(top_view(points).round(12), axis=0)
    if len(pts) < 3:
        return pts

    def chain(seq: FloatArray) -> list[FloatArray]:
        out: list[FloatArray] = []
        for p in seq:
            while len(out) >= 2 and _turn(out[-2], out[-1], p) <= 0.0:
                out.pop()
            out.append(p)
        return out

    lower, upper = chain(pts), chain(pts[::-1])
    return np.asarray(lower[:-1] + upper[:-1])


def _bounds_edges(bounds: Sequence[Sequence[float]]) -> list[FloatArray]:
    """The 12 edges of the bounds box."""
    corners = np.array([[bounds[0][i], bounds[1][j], bounds[2][k]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    edges = []
    for a in range(8):
        for b in range(a + 1, 8):
            if bin(a ^ b).count("1") == 1:  # corners differing in one coordinate
                edges.append(corners[[a, b]])
    return edges


def _wire_sphere(center: Sequence[float], radius: float, num: int = 16) -> tuple[FloatArray, FloatArray, FloatArray]:
    u, v = np.meshgrid(np.linspace(0.0, 2.0 * math.pi, num), np.linspace(0.0, math.pi, num // 2 + 1))
    return (center[0] + radius * np.cos(u) * np.sin(v), center[1] + radius * np.sin(u) * np.sin(v),
            center[2] + radius * np.cos(v))


def draw_scene_3d(ax: Any, scene: Scene, num: int = SURFACE_POINTS) -> None:
    """Bounds box, obstacles as translucent surfaces, start point and goal ball (wire sphere) on an ``Axes3D``."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    # Layers by role, not by mplot3d's depth sort (which buries the path under
    # a dense tree): bounds, obstacles, tree, path, start and goal.
    ax.computed_zorder = False
    ax.add_collection3d(Line3DCollection(_bounds_edges(scene.bounds), colors="black", linewidths=0.8, zorder=1))
    for shape, colour in zip(scene.obstacles, _height_colours(scene)):
        kind, mesh = _mesh(shape, num)
        if kind == "faces":
            ax.add_collection3d(Poly3DCollection(list(mesh), facecolors=colour, edgecolors=(0, 0, 0, 0.25),
                                                 linewidths=0.3, alpha=_SURFACE_ALPHA + 0.1, zorder=2))
        else:
            ax.plot_surface(*mesh, color=colour, alpha=_SURFACE_ALPHA, linewidth=0, edgecolor="none", antialiased=True,
                            shade=True, zorder=2)
    ax.plot_wireframe(*_wire_sphere(scene.goal, scene.goal_radius), color="tab:green", linewidth=0.6, alpha=0.9,
                      zorder=5)
    start = _start_point(scene)
    ax.scatter([start[0]], [start[1]], [start[2]], color="black", s=18, depthshade=False, zorder=5)
    _unclip(ax)
    (x_lo, x_hi), (y_lo, y_hi), (z_lo, z_hi) = scene.bounds
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(y_lo, y_hi)
    ax.set_zlim(z_lo, z_hi)
    # Equal scale on the three axes: a sphere looks round, a column tall.
    ax.set_box_aspect((x_hi - x_lo, y_hi - y_lo, z_hi - z_lo))
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):  # the default ticks crowd the label of a long axis
        axis.set_major_locator(MaxNLocator(5))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


def draw_top_view(ax: Any, scene: Scene, num: int = SURFACE_POINTS) -> None:
    """The x-y projection of a 3-D scene: bounds, obstacle shadows, goal disc and start."""
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Circle, Rectangle

    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds[0], scene.bounds[1]
    ax.add_patch(Rectangle((x_lo, y_lo), x_hi - x_lo, y_hi - y_lo, fill=False, edgecolor="black", linewidth=1.2))
    shadows = [convex_hull_xy(shape_mesh_points(shape, num)) for shape in scene.obstacles]
    if shadows:
        ax.add_collection(PolyCollection(shadows, facecolors=_height_colours(scene), edgecolors="0.35",
                                         linewidths=0.5, alpha=_SHADOW_ALPHA))
    ax.add_patch(Circle(tuple(top_view(scene.goal)), scene.goal_radius, facecolor="tab:green", alpha=0.35))
    start = _start_point(scene)
    ax.plot([start[0]], [start[1]], marker="o", color="black", linestyle="none")
    margin = 0.03 * max(x_hi - x_lo, y_hi - y_lo)
    ax.set_xlim(x_lo - margin, x_hi + margin)
    ax.set_ylim(y_lo - margin, y_hi + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def draw_tree_and_path_3d(ax3: Any, ax_top: Any | None, tree: Sequence[Any], path: Any, color: str,
                          label: str) -> None:
    """Tree edges (thin) and the path (thick) in the 3-D view and, projected, in the top view."""
    from matplotlib.collections import LineCollection
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    from matplotlib import patheffects

    segs = [np.asarray(e, dtype=float) for e in tree if len(e) >= 2]
    if segs:
        # Fainter as the tree grows: tens of thousands of edges at a fixed alpha hide everything.
        alpha = float(np.clip(0.6 * math.sqrt(2000.0 / len(segs)), 0.1, 0.6))
        ax3.add_collection3d(Line3DCollection(segs, colors="0.45", linewidths=0.3, alpha=alpha, zorder=3))
        if ax_top is not None:
            ax_top.add_collection(LineCollection([top_view(s) for s in segs], colors="0.6", linewidths=0.3, alpha=alpha))
    p = np.asarray(path, dtype=float)
    if p.ndim == 2 and len(p):
        halo = [patheffects.withStroke(linewidth=4.0, foreground="white")]
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=color, linewidth=2.2, label=label, zorder=4, path_effects=halo)
        if ax_top is not None:
            ax_top.plot(p[:, 0], p[:, 1], color=color, linewidth=2.0, label=label, path_effects=halo)
    _unclip(ax3)


def _unclip(ax3: Any) -> None:
    """Draw the 3-D view's artists unclipped.

    mplot3d clips artists to the axes' box, but the projected bounds box of
    a long scene reaches a few pixels past it (and, zoomed, far past it: the
    start, the goal ball and box edges of ``columns3d`` were cut off). Every
    artist lies within the bounds, which are the view's limits, so nothing
    spills into the neighbouring panel.
    """
    for artist in [*ax3.collections, *ax3.lines]:
        artist.set_clip_on(False)


def _start_point(scene: Scene) -> tuple[float, ...]:
    # A 3-D start is the position (whole-state starts are 2-D legacy only).
    return tuple(float(v) for v in scene.start)


def height_colorbar(fig: Any, ax: Any, scene: Scene) -> None:
    """A colour bar of the obstacles' centre heights beside ``ax`` (the slice of the map they use)."""
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import ListedColormap, Normalize

    if not scene.obstacles:
        return
    cmap = ListedColormap(colormaps[_CMAP](np.linspace(0.15, 0.85, 256)))
    # An inset beside the axes: as tall as the (equal-aspect) top view, not as its grid cell.
    cax = ax.inset_axes((1.03, 0.0, 0.035, 1.0))
    fig.colorbar(ScalarMappable(norm=Normalize(*scene.bounds[2]), cmap=cmap), cax=cax,
                 label="obstacle centre height z [m]")


def scene_panels(fig: Any, scene: Scene, rows: int = 1, pairs: int = 1, right: float = 0.97) -> list[tuple[Any, Any]]:
    """``rows * pairs`` pairs of a 3-D view and its top view beside it, on a grid of ``rows`` x ``2 pairs`` cells.

    The 3-D view gets the wider cell (the mplot3d box wastes a margin
    around itself); both show the whole scene. ``right`` is the grid's
    right edge (a fraction of the figure): less leaves room for a colour bar.
    """
    grid = fig.add_gridspec(rows, 2 * pairs, width_ratios=[1.45, 1.0] * pairs, wspace=0.3, hspace=0.25,
                            left=0.01, right=right, top=0.9, bottom=0.07)
    panels = []
    for i in range(rows):
        for j in range(pairs):
            ax3 = fig.add_subplot(grid[i, 2 * j], projection="3d")
            draw_scene_3d(ax3, scene)
            ax_top = fig.add_subplot(grid[i, 2 * j + 1])
            draw_top_view(ax_top, scene)
            panels.append((ax3, ax_top))
    return panels
