"""Time in the pictures of moving scenes: paths coloured by time, obstacle traces, the time colour bar.

Shared by the still figures (:func:`cbf_ompl.app.plotting.plot_plan`, 2-D
and 3-D) and the animations (:mod:`cbf_ompl.app.animation`). A moving
obstacle only translates (its orientation and size are fixed, see
:mod:`cbf_ompl.geometry.motion`), so its outline at time ``t`` is its outline
at ``t = 0`` shifted by the offset ``o(t)``; every picture draws it that way,
from the scene's own motion, and never a second formula of it.

Times are those of the plan's states: state ``k`` is at the sequential sum
of the step durations before it (:func:`times_from_durations`).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import ParameterError
from ..geometry.scene import Scene

__all__ = [
    "DEFAULT_HORIZON",
    "TIME_CMAP",
    "centre_trace",
    "collisions_at_times",
    "draw_timed_path",
    "draw_traces",
    "nominal_times",
    "plan_times",
    "plot_plan_moving",
    "positions_at",
    "time_colorbar",
    "time_norm",
    "times_from_durations",
    "trace_horizon",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: Colour map of time (the 3-D figures use viridis for the obstacles' heights).
TIME_CMAP = "plasma"
# plasma's last tenth is a pale yellow that vanishes on white.
_CMAP_RANGE = (0.0, 0.88)
#: The time span [s] drawn for a moving scene without a path.
DEFAULT_HORIZON = 20.0
# Points per trace (the knots in between are added, so corners are exact).
_TRACE_POINTS = 200
# Faint outlines per moving obstacle, besides the one at t = 0.
_GHOSTS = 4
# Path points checked for collisions at their times in a still figure.
_COLLISION_CHECKS = 2000


def times_from_durations(durations: ArrayLike) -> FloatArray:
    """The time of every state of a trajectory from its step durations, ``(L,)`` from ``(L - 1,)``.

    The root is at ``t = 0``; state ``k`` is at the *sequential* sum
    ``((0 + d_0) + d_1) + ...`` (``np.cumsum`` sums sequentially), which is
    how the core accumulates time, so the result matches it bit for bit.

    Raises
    ------
    ParameterError
        On field ``"durations"`` for a non-finite or negative duration.
    """
    d = np.asarray(durations, dtype=float).reshape(-1)
    if not np.all(np.isfinite(d)) or np.any(d < 0.0):
        raise ParameterError("durations", d.tolist()[:8], "expected finite durations >= 0 [s]")
    return np.concatenate([[0.0], np.cumsum(d)])


def nominal_times(points: ArrayLike, speed: float) -> FloatArray:
    """Times of a path driven at constant ``speed`` [m/s] along its reference points, ``(L,)``.

    For pictures of a path that carries no times (a planner that does not
    plan in time); :func:`plan_times` says when it is used.
    """
    p = np.asarray(points, dtype=float)
    if len(p) == 0:
        return np.zeros(0)
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)]) / float(speed)


def plan_times(record: dict[str, Any], points: ArrayLike, robot: Any) -> tuple[FloatArray, bool]:
    """The times of a planned path's states, and whether they are the plan's own.

    The plan's own are the record's ``"times"`` (one per path state), else
    the times of its ``"durations"`` (:func:`times_from_durations`). A path
    without either is timed at the robot's top speed ``v_max`` along its
    reference points (:func:`nominal_times`); on a moving scene such a
    picture shows where the robot *would* be, which is what a planner that
    ignores time risks.
    """
    p = np.asarray(points, dtype=float)
    n = len(p)
    times = record.get("times")
    if times is not None and len(times) == n:
        return np.asarray(times, dtype=float), True
    durations = record.get("durations")
    if durations is not None and len(durations) == n - 1:
        return times_from_durations(durations), True
    speed = float(getattr(robot, "v_max", 1.0))
    return nominal_times(p, speed), False


def positions_at(points: ArrayLike, times: ArrayLike, t: ArrayLike) -> FloatArray:
    """The reference point at times ``t``: linear in time between consecutive states (the segment semantics).

    Held at the first state before its time and at the last after it.
    Returns ``(N, D)`` for ``N`` times.
    """
    p = np.asarray(points, dtype=float)
    ts = np.asarray(times, dtype=float)
    tt = np.atleast_1d(np.asarray(t, dtype=float))
    return np.column_stack([np.interp(tt, ts, p[:, i]) for i in range(p.shape[1])])


def collisions_at_times(scene: Scene, points: ArrayLike, times: ArrayLike, limit: int = _COLLISION_CHECKS
                        ) -> tuple[NDArray[np.int64], int]:
    """The indices of path points that touch an obstacle at their own time, and how many points were checked.

    Each point is checked in ``scene.snapshot(t)`` (the scene's own free-space
    test with the obstacles where they are at its time), about 3 ms a point;
    a path of more than ``limit`` points is checked at ``limit`` of them,
    evenly spaced (the picture says so).
    """
    p = np.asarray(points, dtype=float)
    t = np.asarray(times, dtype=float)
    idx = np.arange(len(p)) if len(p) <= limit else np.unique(np.linspace(0, len(p) - 1, limit).round().astype(int))
    hits = [int(k) for k in idx if not bool(scene.snapshot(float(t[k])).is_free(p[k][None, :])[0])]
    return np.asarray(hits, dtype=np.int64), len(idx)


def trace_horizon(scene: Scene, times: ArrayLike | None) -> float:
    """The time span a picture shows: the plan's last time, or :data:`DEFAULT_HORIZON` without a path."""
    if times is not None and len(times) and float(np.asarray(times)[-1]) > 0.0:
        return float(np.asarray(times)[-1])
    return DEFAULT_HORIZON


def centre_trace(scene: Scene, i: int, t_end: float) -> FloatArray:
    """Positions of obstacle ``i``'s centre over ``[0, t_end]``, ``(K, D)``, with its knots inside."""
    motion = scene.motion(i)
    c = np.asarray(scene.obstacles[i].center, dtype=float)
    if motion is None:
        return c[None, :]
    ts = np.union1d(np.linspace(0.0, t_end, _TRACE_POINTS), motion.knots_between(0.0, t_end))
    return c + motion.offset(ts)


def _cmap() -> Any:
    from matplotlib import colormaps
    from matplotlib.colors import ListedColormap

    return ListedColormap(colormaps[TIME_CMAP](np.linspace(*_CMAP_RANGE, 256)))


def time_norm(t_end: float) -> Any:
    """The colour scale of time, ``[0, t_end]``."""
    from matplotlib.colors import Normalize

    return Normalize(0.0, max(float(t_end), 1e-9))


def time_colorbar(fig: Any, cax_or_ax: Any, norm: Any, *, inset: Sequence[float] | None = None,
                  orientation: str = "vertical") -> Any:
    """A colour bar labelled ``time [s]``: in ``cax_or_ax`` itself, or in an inset of it at ``inset``."""
    from matplotlib.cm import ScalarMappable

    cax = cax_or_ax.inset_axes(tuple(inset)) if inset is not None else cax_or_ax
    return fig.colorbar(ScalarMappable(norm=norm, cmap=_cmap()), cax=cax, orientation=orientation, label="time [s]")


def draw_timed_path(ax: Any, points: ArrayLike, times: ArrayLike, norm: Any, label: str, *,
                    three_d: bool = False) -> None:
    """The path's reference points as segments coloured by the time at their middle."""
    from matplotlib.collections import LineCollection
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    from .plotting3d import top_view

    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or len(p) < 2:
        return
    t = np.asarray(times, dtype=float)
    segs = np.stack([p[:-1], p[1:]], axis=1)
    mid = 0.5 * (t[:-1] + t[1:])
    cls = Line3DCollection if three_d else LineCollection
    coll = cls(segs if three_d else top_view(segs), cmap=_cmap(), norm=norm, linewidths=2.4, label=label,
               zorder=4)
    coll.set_array(mid)
    if three_d:
        ax.add_collection3d(coll)
    else:
        ax.add_collection(coll)


def _ghost_times(t_end: float) -> FloatArray:
    return np.linspace(0.0, t_end, _GHOSTS + 1)[1:]


def draw_traces(ax: Any, scene: Scene, t_end: float, norm: Any, *, three_d: bool = False) -> None:
    """Each moving obstacle's trace: its centre's path over ``[0, t_end]`` and faint outlines at a few times.

    The outlines (2-D: the bare shape; 3-D top view: its x-y shadow) are at
    ``t_end / 4, t_end / 2, ...`` in the time colours, so a robot position
    of the path can be matched to where the obstacle was then. In the 3-D
    view (``three_d``) only the centre traces are drawn: surfaces at
    several times would hide the path.
    """
    if not scene.is_moving:
        return
    from .plotting3d import top_view

    cmap = _cmap()
    ghosts = _ghost_times(t_end)
    for i, ob in enumerate(scene.obstacles):
        motion = scene.motion(i)
        if motion is None:
            continue
        trace = centre_trace(scene, i, t_end)
        if three_d:
            ax.plot(trace[:, 0], trace[:, 1], trace[:, 2], color="0.25", linewidth=1.0, linestyle="--", zorder=3)
            end = trace[-1]
            ax.scatter([end[0]], [end[1]], [end[2]], color=cmap(norm(t_end)), s=14, depthshade=False, zorder=3)
            continue
        ax.plot(trace[:, 0], trace[:, 1], color="0.25", linewidth=0.9, linestyle="--", zorder=3)
        ax.plot([trace[-1, 0]], [trace[-1, 1]], marker="o", markersize=3.5, color=cmap(norm(t_end)), zorder=3)
        outline = _outline_xy(ob)
        for t in ghosts:
            shifted = outline + top_view(motion.offset(float(t)))
            ax.fill(shifted[:, 0], shifted[:, 1], facecolor="none", edgecolor=cmap(norm(t)), linewidth=0.9,
                    alpha=0.75, zorder=2.5)


def _outline_xy(shape: Any) -> FloatArray:
    """A shape's outline in the x-y plane: a 2-D shape's own, a 3-D shape's top-view shadow."""
    if len(shape.center) == 2:
        return np.asarray(shape.outline(), dtype=float)
    from .plotting3d import convex_hull_xy, shape_mesh_points

    return convex_hull_xy(shape_mesh_points(shape))


def plot_plan_moving(scene: Scene, record: dict[str, Any], tree: Sequence[Any], out: Path, *,
                     path: ArrayLike | None, times: ArrayLike | None) -> Path:
    """:func:`plot_plan` of a moving scene: the obstacles at t = 0, their traces, the path coloured by time."""
    from .plotting import _draw_tree_and_path, _save, draw_scene, new_figure
    from .plotting3d import draw_tree_and_path_3d, height_colorbar, scene_panels

    cost = record.get("cost")
    label = f"{record['planner']}: " + (f"{cost:.2f} m" if cost is not None else "no path")
    title = f"{record['planner']} / {record['robot']} / {record['scene']} ({record['status']})"
    points = np.asarray(path if path is not None else [], dtype=float)
    timed = times is not None and len(points) >= 2 and len(times) == len(points)
    t_end = trace_horizon(scene, times if timed else None)
    norm = time_norm(t_end)
    if scene.dim == 3:
        fig = new_figure(15.0, 6.0)
        ((ax3, ax_top),) = scene_panels(fig, scene, right=0.84)
        draw_tree_and_path_3d(ax3, ax_top, tree, [] if timed else points, "tab:blue", label)
        if timed:
            draw_timed_path(ax3, points, times, norm, label, three_d=True)
            draw_timed_path(ax_top, points, times, norm, label)
            _mark_collisions(ax_top, scene, points, times, ax3=ax3)
        draw_traces(ax3, scene, t_end, norm, three_d=True)
        draw_traces(ax_top, scene, t_end, norm)
        height_colorbar(fig, ax_top, scene)
        time_colorbar(fig, ax_top, norm, inset=(1.2, 0.0, 0.035, 1.0))
        fig.suptitle(f"{title}; robot radius {scene.robot_radius:g} m; obstacles at t = 0, dashed: their centres' paths")
        ax_top.set_title("top view (x-y)", fontsize="medium")
        ax = ax_top
    else:
        (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
        # As wide as the workspace is: a corridor is no square.
        aspect = (y_hi - y_lo) / max(x_hi - x_lo, 1e-12)
        fig = new_figure(9.0, float(np.clip(8.0 * aspect + 1.6, 3.0, 9.0)))
        ax = fig.add_subplot(1, 1, 1)
        draw_scene(ax, scene)
        draw_traces(ax, scene, t_end, norm)
        _draw_tree_and_path(ax, tree, [] if timed else points, "tab:blue", label)
        if timed:
            draw_timed_path(ax, points, times, norm, label)
            _mark_collisions(ax, scene, points, times)
        time_colorbar(fig, ax, norm, inset=(1.02, 0.0, 0.025, 1.0))
        ax.set_title(f"{title}\nobstacles at t = 0; dashed: their centres' paths, outlines at later times",
                     fontsize="medium")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", fontsize="small")
    return _save(fig, out, tight=scene.dim != 3)


def _mark_collisions(ax: Any, scene: Scene, points: FloatArray, times: Any, *, ax3: Any | None = None) -> None:
    """Red crosses where the path touches an obstacle at its own time (in the legend with their count)."""
    hits, checked = collisions_at_times(scene, points, times)
    if not len(hits):
        return
    of = f" of {checked} checked" if checked < len(points) else ""
    label = f"touches an obstacle at its time ({len(hits)} points{of})"
    bad = points[hits]
    ax.plot(bad[:, 0], bad[:, 1], linestyle="none", marker="x", markersize=3.5, color="red", zorder=6, label=label)
    if ax3 is not None:
        ax3.plot(bad[:, 0], bad[:, 1], bad[:, 2], linestyle="none", marker="x", markersize=4, color="red", zorder=6)
