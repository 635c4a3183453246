"""Figures for ``plan --plot``, ``bench`` and ``plot`` (matplotlib, Agg).

Every figure is a bare :class:`matplotlib.figure.Figure` on an Agg canvas:
no pyplot state is created, so library calls never open windows or touch
the caller's backend.

Benchmark figures are drawn from the SQLite database alone (plus the
``extras.json`` sidecar that ``bench`` writes beside it for trees, paths
and sampler adaptations), so ``cbf-ompl plot DIR/benchmark.db`` redraws
exactly what ``bench`` drew.
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import ParameterError
from ..geometry.scene import Scene
from .bench_figure_data import read_database, read_extras, scene_of
from .plotting3d import draw_scene_3d, draw_top_view, draw_tree_and_path_3d, height_colorbar, scene_panels

__all__ = [
    "draw_scene",
    "inflated_outline",
    "new_figure",
    "plot_benchmark",
    "plot_plan",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

# Grid (vertex counts, times) on which the convergence curves are evaluated.
_GRID_POINTS = 60
# Two-sided 95% normal quantile, for the confidence band of the mean.
_Z95 = 1.959964


def new_figure(width: float = 7.0, height: float = 7.0) -> Any:
    """A Figure on an Agg canvas (no pyplot)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as e:  # pragma: no cover - matplotlib is a dependency of plotting only
        raise ParameterError("plot", "matplotlib", "plotting needs matplotlib: pip install cbf-ompl[plot]") from e
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _draw_map(ax: Any, scene: Scene) -> None:
    """A map scene's grid (free white, occupied black, unknown grey) under its inflated cover."""
    grid, free = scene.map, scene.map_free_space()
    if grid is None or free is None:
        return
    from matplotlib.collections import PatchCollection
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Circle

    (x0, x1), (y0, y1) = grid.extent
    # Cell classes FREE, OCCUPIED, UNKNOWN (cbf_ompl.geometry.gridmap) -> colours.
    cmap = ListedColormap(["white", "black", "0.6"])
    ax.imshow(grid.cells, origin="lower", extent=(x0, x1, y0, y1), cmap=cmap, vmin=0, vmax=2,
              interpolation="nearest", zorder=0)
    r = scene.robot_radius
    circles = [Circle((float(c[0]), float(c[1])), float(r0 + r)) for c, r0 in zip(free.cover.centers, free.cover.radii)]
    ax.add_collection(PatchCollection(circles, facecolor="tab:red", edgecolor="none", alpha=0.12, zorder=0.5))


def inflated_outline(shape: Any, robot_radius: float, inflation: str, num: int = 256) -> FloatArray:
    """Boundary of the region the planner keeps the reference point out of around a 2-D ``shape``, ``(num, 2)``.

    It is the zero level set of the shape's own barrier (built by
    ``type(shape).barrier``, inflated by ``robot_radius`` as the planner
    builds it), found by bisection along ``num`` rays from the shape's
    centre, so the picture shows what is avoided and not a second formula of
    it. Each point is on the free side of the boundary, within 1e-12 of it
    relative to the ray's length. This assumes the unsafe set is star-shaped
    about the centre, which holds for every built-in shape (all are convex
    and the unsafe set holds the centre: an ellipse of the contain or paper
    family, a Minkowski sum with the robot disc).
    """
    barrier = type(shape).barrier([shape], robot_radius, inflation)
    c = np.asarray(shape.center, dtype=float)
    ang = np.linspace(0.0, 2.0 * math.pi, num, endpoint=False)
    u = np.column_stack([np.cos(ang), np.sin(ang)])

    def h(t: FloatArray) -> FloatArray:
        return np.asarray(barrier.compute_barrier(c + t[:, None] * u), dtype=float)[:, 0]

    reach = float(np.max(np.linalg.norm(np.asarray(shape.outline(num), dtype=float) - c, axis=1)))
    hi = np.full(num, reach + 2.0 * robot_radius + 1e-9)
    for _ in range(60):  # grow any ray that has not left the unsafe set yet
        inside = h(hi) <= 0.0
        if not inside.any():
            break
        hi = np.where(inside, 2.0 * hi, hi)
    lo = np.zeros(num)
    for _ in range(50):  # halves the bracket below 1e-15 of its length
        mid = 0.5 * (lo + hi)
        inside = h(mid) <= 0.0
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    return c + hi[:, None] * u


def draw_scene(ax: Any, scene: Scene) -> None:
    """Bounds, inflated and bare obstacles, start and goal on ``ax``.

    A 2-D scene on plain axes; a 3-D scene on an ``Axes3D`` (obstacles as
    surfaces, :func:`cbf_ompl.app.plotting3d.draw_scene_3d`) or, on plain
    axes, as its top view (:func:`cbf_ompl.app.plotting3d.draw_top_view`).
    """
    if scene.dim == 3:
        if getattr(ax, "name", "") == "3d":
            draw_scene_3d(ax, scene)
        else:
            draw_top_view(ax, scene)
        return
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Circle, Rectangle

    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
    ax.add_patch(Rectangle((x_lo, y_lo), x_hi - x_lo, y_hi - y_lo, fill=False, edgecolor="black", linewidth=1.2))
    _draw_map(ax, scene)
    if scene.obstacles:
        bare = [np.asarray(ob.outline(), dtype=float) for ob in scene.obstacles]
        if scene.robot_radius > 0.0:
            grown = [inflated_outline(ob, scene.robot_radius, scene.inflation) for ob in scene.obstacles]
            ax.add_collection(PolyCollection(grown, facecolors="0.85", edgecolors="0.5", linewidths=1.0))
        ax.add_collection(PolyCollection(bare, facecolors="0.55", edgecolors="none"))
    ax.add_patch(Circle(scene.goal, scene.goal_radius, facecolor="tab:green", alpha=0.35))
    ax.plot(*scene.start_xy, marker="o", color="black", linestyle="none")
    margin = 0.03 * max(x_hi - x_lo, y_hi - y_lo)
    ax.set_xlim(x_lo - margin, x_hi + margin)
    ax.set_ylim(y_lo - margin, y_hi + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _draw_tree_and_path(ax: Any, tree: Sequence[Any], path: Any, color: str, label: str) -> None:
    from matplotlib.collections import LineCollection

    segs = [np.asarray(e, dtype=float) for e in tree if len(e) >= 2]
    if segs:
        ax.add_collection(LineCollection(segs, colors="0.6", linewidths=0.4, alpha=0.7))
    xy = np.asarray(path, dtype=float)
    if xy.ndim == 2 and len(xy):
        ax.plot(xy[:, 0], xy[:, 1], color=color, linewidth=2.0, label=label)


def _save(fig: Any, out: Path, tight: bool = True) -> Path:
    """Write ``fig`` to ``out``; ``tight=False`` keeps a layout placed by hand (the 3-D figures')."""
    out = Path(out)
    if tight:
        fig.tight_layout()
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=110)
    except OSError as e:
        raise ParameterError("out", str(out), f"cannot write the figure: {e.strerror or e}") from e
    log.info("wrote %s", out)
    return out


def plot_plan(scene: Scene, record: dict[str, Any], tree: Sequence[Any], out: Path, *,
              path: ArrayLike | None = None, times: ArrayLike | None = None) -> Path:
    """Draw one ``plan`` run: scene, tree and path; a 3-D scene as a 3-D view beside its top view.

    A moving scene also shows time (:mod:`cbf_ompl.app.plotting_moving`):
    the obstacles at ``t = 0``, each moving obstacle's trace over the path's
    time span (its centre's path and faint outlines at a few times), the
    path coloured by ``times`` and a colour bar labelled ``time [s]``. A
    static scene's figure is unchanged (``times`` is not used).

    Parameters
    ----------
    scene, record
        The scene and the run record (:func:`cbf_ompl.app.plan.plan_once`).
    tree
        Tree edges, each ``(K, D)`` reference points.
    out
        Image file to write.
    path
        The path's reference points ``(N, D)`` (``robot.position(states)``);
        None draws no path.
    times
        The time of each path point [s], ``(N,)`` (moving scenes only; see
        :func:`cbf_ompl.app.plotting_moving.plan_times`). None on a moving
        scene draws the path in one colour and the traces over
        :data:`~cbf_ompl.app.plotting_moving.DEFAULT_HORIZON`.
    """
    # getattr: a scene-like object without motion (as tests and callers pass) is static.
    if getattr(scene, "is_moving", False):
        from .plotting_moving import plot_plan_moving

        return plot_plan_moving(scene, record, tree, out, path=path, times=times)
    cost = record.get("cost")
    label = f"{record['planner']}: " + (f"{cost:.2f} m" if cost is not None else "no path")
    title = f"{record['planner']} / {record['robot']} / {record['scene']} ({record['status']})"
    points = np.asarray(path if path is not None else [], dtype=float)
    if scene.dim == 3:
        fig = new_figure(14.0, 5.5)
        ((ax3, ax_top),) = scene_panels(fig, scene, right=0.92)
        draw_tree_and_path_3d(ax3, ax_top, tree, points, "tab:blue", label)
        height_colorbar(fig, ax_top, scene)
        fig.suptitle(f"{title}; robot radius {scene.robot_radius:g} m")
        ax_top.set_title("top view (x-y)", fontsize="medium")
        ax = ax_top
    else:
        fig = new_figure()
        ax = fig.add_subplot(1, 1, 1)
        draw_scene(ax, scene)
        _draw_tree_and_path(ax, tree, points, "tab:blue", label)
        ax.set_title(title)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", fontsize="small")
    return _save(fig, out, tight=scene.dim != 3)



# ---------------------------------------------------------------- benchmark


def _planner_label(name: str) -> str:
    return name.split("_", 1)[1] if name.startswith(("geometric_", "control_")) else name


def _mean_band(values: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mean and 95% band over runs (axis 0), ignoring runs without a solution (inf/nan)."""
    v = np.where(np.isfinite(values), values, np.nan)
    n = np.sum(np.isfinite(v), axis=0)
    # Grid points where fewer than two runs have a solution give NaN
    # statistics on purpose (no band there); numpy's warnings are noise.
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(np.where(n[None, :] > 0, v, 0.0), axis=0)
        mean = np.where(n > 0, mean, np.nan)
        sd = np.nanstd(np.where(n[None, :] > 0, v, 0.0), axis=0, ddof=1) if v.shape[0] > 1 else np.zeros_like(mean)
        half = _Z95 * np.where(n > 1, sd / np.sqrt(np.maximum(n, 1)), 0.0)
    return mean, mean - half, mean + half


def _step_eval(xs: FloatArray, ys: FloatArray, grid: FloatArray) -> FloatArray:
    """Best cost known at each grid point (the last sample at or before it)."""
    idx = np.searchsorted(xs, grid, side="right") - 1
    return np.where(idx >= 0, ys[np.clip(idx, 0, None)], np.inf)


def _final_length(r: dict[str, Any]) -> float:
    """A run's final path length [m]: never OMPL's control "solution length", which is a duration [s]."""
    for key in ("solution_path_length", "best_cost"):
        v = r.get(key)
        if v is not None and math.isfinite(float(v)):
            return float(v)
    if str(r["planner"]).startswith("geometric_") and r.get("solution_length") is not None:
        return float(r["solution_length"])
    return math.nan


def _plot_series(ax_v: Any, ax_t: Any, name: str, color: str, series: list[FloatArray]) -> tuple[bool, bool]:
    """Mean curves of one planner's progress series; returns (drawn against vertices, anything finite)."""
    t_max = max(s[-1, 0] for s in series)
    grid_t = np.linspace(0.0, t_max, _GRID_POINTS)
    m, lo, hi = _mean_band(np.stack([_step_eval(s[:, 0], s[:, 1], grid_t) for s in series]))
    ax_t.plot(grid_t, m, color=color, label=_planner_label(name))
    ax_t.fill_between(grid_t, lo, hi, color=color, alpha=0.2)
    with_v = [s for s in series if np.isfinite(s[:, 2]).all()]
    if not with_v:
        return False, False
    v_max = max(s[-1, 2] for s in with_v)
    grid_v = np.linspace(1.0, max(v_max, 2.0), _GRID_POINTS)
    m, lo, hi = _mean_band(np.stack([_step_eval(s[:, 2], s[:, 1], grid_v) for s in with_v]))
    ax_v.plot(grid_v, m, color=color, label=_planner_label(name))
    ax_v.fill_between(grid_v, lo, hi, color=color, alpha=0.2)
    return True, bool(np.isfinite(m).any())


def _convergence(ax_v: Any, ax_t: Any, runs: list[dict[str, Any]], prog: dict[int, FloatArray]) -> None:
    """Path length [m] against vertices and time, every planner (control planners in metres too)."""
    by_planner: dict[str, list[dict[str, Any]]] = {}
    for r in runs:
        by_planner.setdefault(r["planner"], []).append(r)
    finite_v = False  # a log axis needs finite positive data
    no_vertices: list[str] = []
    no_metres: list[str] = []
    for k, (name, rs) in enumerate(sorted(by_planner.items())):
        color = f"C{k % 10}"
        series = [prog[r["runid"]] for r in rs if r["runid"] in prog and len(prog[r["runid"]])]
        if series:
            drawn, finite = _plot_series(ax_v, ax_t, name, color, series)
            finite_v |= finite
            if drawn:
                continue
        # Without a progress series with vertex counts (stock planners other
        # than RRT*-family, control planners), one point per solved run: the
        # final vertex count OMPL records (graph states) against the final
        # length; runs without vertex counts (a plain Benchmark of our
        # planners) on the time panel only.
        solved = [r for r in rs if r.get("solved")]
        pts = [(float(r["graph_states"]), _final_length(r)) for r in solved if r.get("graph_states")]
        if pts and any(math.isfinite(y) for _, y in pts):
            arr = np.asarray(pts)
            ax_v.scatter(arr[:, 0], arr[:, 1], color=color, s=12, marker="x", label=_planner_label(name) + " (final)")
            finite_v = True
        elif pts:
            no_metres.append(_planner_label(name))
        elif solved and not series:
            no_vertices.append(_planner_label(name))
            tp = [(float(r["time"]), _final_length(r)) for r in solved if r.get("time") is not None]
            if tp:
                arr = np.asarray(tp)
                ax_t.scatter(arr[:, 0], arr[:, 1], color=color, s=12, marker="x",
                             label=_planner_label(name) + " (final)")
    if no_vertices:
        log.warning(
            "no vertex counts recorded for %s (graph_states 0: a Benchmark without instrument_benchmark? "
            "see docs/benchmarks-plain.md): shown against time only",
            ", ".join(no_vertices),
        )
    if no_metres:
        log.warning(
            "no path length in metres recorded for %s (a control path's OMPL solution length is its duration; "
            "databases from before the 'solution path length' column): not drawn",
            ", ".join(no_metres),
        )
    # Stock planners build thousands of vertices where ours build tens.
    if finite_v:
        ax_v.set_xscale("log")
    for ax, xl in ((ax_v, "number of vertices"), (ax_t, "time [s]")):
        ax.set_xlabel(xl)
        ax.set_ylabel("path length [m]")
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="small")


def _success(ax_s: Any, ax_f: Any, runs: list[dict[str, Any]]) -> None:
    names = sorted({r["planner"] for r in runs})
    rate = [np.mean([bool(r.get("solved")) for r in runs if r["planner"] == n]) for n in names]
    ax_s.bar(range(len(names)), rate, color=[f"C{i % 10}" for i in range(len(names))])
    ax_s.set_xticks(range(len(names)), [_planner_label(n) for n in names], rotation=35, ha="right", fontsize="small")
    ax_s.set_ylim(0, 1.05)
    ax_s.set_ylabel("success rate")
    data = []
    for n in names:
        vals = [r.get("first_solution_time") for r in runs if r["planner"] == n]
        data.append([float(v) for v in vals if v is not None and math.isfinite(float(v))])
    ax_f.boxplot([d if d else [math.nan] for d in data])
    ax_f.set_xticks(range(1, len(names) + 1), [_planner_label(n) for n in names], rotation=35, ha="right",
                    fontsize="small")
    ax_f.set_ylabel("time to first solution [s]")


def plot_benchmark(db: Path, out_dir: Path | None = None) -> list[Path]:
    """Draw the benchmark figures from ``db`` (and its ``extras.json``) into ``out_dir``.

    Figures: ``convergence.png`` (mean path length against vertices and
    against time with 95% bands, the paper's Fig. 5), ``paths.png`` (each
    planner's best path and tree), ``adaptation.png`` (the adaptive
    sampler's density level sets and elite samples, the paper's Fig. 4; only
    when a run adapted) and ``success.png`` (success rate and time to first
    solution).

    Raises
    ------
    ParameterError
        If ``db`` is not a readable benchmark database.
    """
    db = Path(db)
    out_dir = Path(out_dir) if out_dir is not None else db.parent
    runs, prog = read_database(db)
    extras = read_extras(db.parent / "extras.json")
    # first-solution data come from the sidecar for stock planners too.
    first = extras.get("first_solution", {})
    for r in runs:
        if r.get("first_solution_time") is None and str(r["runid"]) in first:
            r["first_solution_time"] = first[str(r["runid"])]
    written: list[Path] = []
    fig = new_figure(12.0, 5.0)
    _convergence(fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2), runs, prog)
    fig.suptitle("Mean path length, 95% confidence band")
    written.append(_save(fig, out_dir / "convergence.png"))
    fig = new_figure(12.0, 5.0)
    _success(fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2), runs)
    written.append(_save(fig, out_dir / "success.png"))
    scene = scene_of(extras)
    best = extras.get("best", {})
    if scene is not None and best:
        written.append(_plot_best_paths(scene, best, out_dir / "paths.png"))
    adaptations = extras.get("adaptations", [])
    if scene is not None and adaptations:
        written.append(_plot_adaptations(scene, adaptations, out_dir / "adaptation.png"))
    return written


def _plot_best_paths(scene: Scene, best: dict[str, Any], out: Path) -> Path:
    """One panel per planner: its best path and tree over the scene (at most three panels a row).

    In 3-D a planner's panel is a 3-D view with its top view beside it (two panels a row).
    """
    if scene.dim == 3:
        return _plot_best_paths_3d(scene, best, out)
    n = len(best)
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig = new_figure(5.0 * cols, 5.0 * rows)
    for k, (name, b) in enumerate(sorted(best.items())):
        ax = fig.add_subplot(rows, cols, k + 1)
        draw_scene(ax, scene)
        _draw_tree_and_path(ax, b.get("tree", []), b.get("path", []), f"C{k % 10}", _cost_label(b))
        ax.set_title(_planner_label(name), fontsize="medium")
        if b.get("path"):
            ax.legend(loc="upper left", fontsize="small")
    return _save(fig, out)


def _cost_label(b: dict[str, Any]) -> str:
    cost = b.get("cost")
    return f"{cost:.2f} m" if cost is not None else "no path"


def _plot_best_paths_3d(scene: Scene, best: dict[str, Any], out: Path) -> Path:
    n = len(best)
    pairs = min(2, n)
    rows = math.ceil(n / pairs)
    fig = new_figure(14.0 * pairs, 6.5 * rows)
    panels = scene_panels(fig, scene, rows, pairs)
    for k, ((name, b), (ax3, ax_top)) in enumerate(zip(sorted(best.items()), panels)):
        draw_tree_and_path_3d(ax3, ax_top, b.get("tree", []), b.get("path", []), f"C{k % 10}", _cost_label(b))
        ax3.set_title(_planner_label(name), fontsize="medium")
        ax_top.set_title(f"{_planner_label(name)}, top view (x-y)", fontsize="medium")
        if b.get("path"):
            ax_top.legend(loc="upper left", fontsize="small")
    for ax3, ax_top in panels[n:]:  # an odd count leaves one pair empty
        ax3.remove()
        ax_top.remove()
    fig.suptitle(f"{scene.name}: best path per planner; robot radius {scene.robot_radius:g} m")
    return _save(fig, out, tight=False)


def _gaussian_kde_xy(points: FloatArray, weights: FloatArray, bandwidth: FloatArray, gx: FloatArray,
                     gy: FloatArray) -> FloatArray:
    """Position marginal of the sampler's weighted Gaussian KDE on a grid."""
    hx, hy = float(bandwidth[0]), float(bandwidth[1])
    dx = (gx.ravel()[:, None] - points[None, :, 0]) / hx
    dy = (gy.ravel()[:, None] - points[None, :, 1]) / hy
    dens = (np.exp(-0.5 * (dx * dx + dy * dy)) * weights[None, :]).sum(axis=1) / (2 * math.pi * hx * hy)
    return dens.reshape(gx.shape)


def _plot_adaptations(scene: Scene, adaptations: list[dict[str, Any]], out: Path) -> Path:
    shown = adaptations[:6]
    cols = min(3, len(shown))
    rows = math.ceil(len(shown) / cols)
    fig = new_figure(5.0 * cols, 5.0 * rows)
    # In 3-D the x-y marginal over the top view (the KDE is a product over the axes).
    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds[0], scene.bounds[1]
    gx, gy = np.meshgrid(np.linspace(x_lo, x_hi, 120), np.linspace(y_lo, y_hi, 120))
    for k, a in enumerate(shown):
        ax = fig.add_subplot(rows, cols, k + 1)
        draw_scene(ax, scene)
        pts = np.asarray(a["points"], dtype=float)
        w = np.asarray(a["weights"], dtype=float)
        bw = np.asarray(a["bandwidth"], dtype=float)
        if len(pts):
            # The marginal in position of the density (the KDE of the elite
            # trajectories' states), which is what Fig. 4 of the paper shows.
            dens = _gaussian_kde_xy(pts, w / max(w.sum(), 1e-300), bw, gx, gy)
            ax.contour(gx, gy, dens, levels=6, cmap="viridis", linewidths=0.8)
            ax.scatter(pts[:, 0], pts[:, 1], s=3, color="tab:red", label="elite samples")
        kl = a.get("kl")
        ax.set_title(f"adaptation {k + 1} (|G|={a.get('num_goal_trajectories')}"
                     + (f", KL={kl:.3g})" if kl is not None else ")"), fontsize="medium")
    return _save(fig, out)
