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

import json
import logging
import math
import sqlite3
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import ParameterError
from ..geometry.shapes._ellipse_geometry import inflated_semi_axes
from ..geometry.scene import Scene

__all__ = [
    "draw_scene",
    "new_figure",
    "plot_benchmark",
    "plot_plan",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

# Grid (vertex counts, times) on which the convergence curves are evaluated.
_GRID_POINTS = 60
# Tables every database written by ompl.tools.readBenchmarkLog has.
_REQUIRED_TABLES = frozenset({"experiments", "plannerConfigs", "runs"})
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


def draw_scene(ax: Any, scene: Scene) -> None:
    """Bounds, inflated and bare obstacles, start and goal disc."""
    from matplotlib.patches import Circle, Ellipse, Rectangle

    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
    ax.add_patch(Rectangle((x_lo, y_lo), x_hi - x_lo, y_hi - y_lo, fill=False, edgecolor="black", linewidth=1.2))
    _draw_map(ax, scene)
    inflated = inflated_semi_axes([ob.semi_axes for ob in scene.obstacles], scene.robot_radius, scene.inflation)
    for ob, (ia, ib) in zip(scene.obstacles, inflated):
        a, b = ob.semi_axes
        ax.add_patch(Ellipse(ob.center, 2 * ia, 2 * ib, angle=ob.angle_deg, facecolor="0.85", edgecolor="0.5"))
        ax.add_patch(Ellipse(ob.center, 2 * a, 2 * b, angle=ob.angle_deg, facecolor="0.55", edgecolor="none"))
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

    segs = [np.asarray(e, dtype=float)[:, :2] for e in tree if len(e) >= 2]
    if segs:
        ax.add_collection(LineCollection(segs, colors="0.6", linewidths=0.4, alpha=0.7))
    xy = np.asarray(path, dtype=float)
    if xy.ndim == 2 and len(xy):
        ax.plot(xy[:, 0], xy[:, 1], color=color, linewidth=2.0, label=label)


def _save(fig: Any, out: Path) -> Path:
    out = Path(out)
    fig.tight_layout()
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=110)
    except OSError as e:
        raise ParameterError("out", str(out), f"cannot write the figure: {e.strerror or e}") from e
    log.info("wrote %s", out)
    return out


def plot_plan(scene: Scene, record: dict[str, Any], tree: Sequence[Any], out: Path) -> Path:
    """Draw one ``plan`` run: scene, tree and path."""
    fig = new_figure()
    ax = fig.add_subplot(1, 1, 1)
    draw_scene(ax, scene)
    cost = record.get("cost")
    label = f"{record['planner']}: " + (f"{cost:.2f} m" if cost is not None else "no path")
    _draw_tree_and_path(ax, tree, record.get("path") or [], "tab:blue", label)
    ax.set_title(f"{record['planner']} / {record['robot']} / {record['scene']} ({record['status']})")
    ax.legend(loc="upper left", fontsize="small")
    return _save(fig, out)


# ---------------------------------------------------------------- benchmark


def _planner_label(name: str) -> str:
    return name.split("_", 1)[1] if name.startswith(("geometric_", "control_")) else name


def _read_runs(con: sqlite3.Connection) -> list[dict[str, Any]]:
    con.row_factory = sqlite3.Row
    cols = {r[1] for r in con.execute("PRAGMA table_info(runs)")}
    want = [c for c in ("best_cost", "solution_length", "solution_path_length", "graph_states", "time", "solved",
                        "first_solution_time", "first_solution_vertices", "status") if c in cols]
    sel = ", ".join(f"r.{c}" for c in want)
    rows = con.execute(
        f"SELECT r.id AS runid, p.name AS planner, e.name AS experiment, {sel} FROM runs r "
        "JOIN plannerConfigs p ON p.id = r.plannerid JOIN experiments e ON e.id = r.experimentid"
    ).fetchall()
    return [dict(r) for r in rows]


def _progress(con: sqlite3.Connection) -> dict[int, FloatArray]:
    cols = {r[1] for r in con.execute("PRAGMA table_info(progress)")}
    if "best_cost" not in cols:
        return {}
    vcol = "vertices" if "vertices" in cols else None
    sel = f"runid, time, best_cost{', ' + vcol if vcol else ', NULL'}"
    out: dict[int, list[tuple[float, float, float]]] = {}
    for runid, t, c, v in con.execute(f"SELECT {sel} FROM progress ORDER BY runid, time"):
        cost = math.inf if c is None else float(c)
        out.setdefault(int(runid), []).append((float(t), cost, math.nan if v is None else float(v)))
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}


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
    runs, prog = _read_database(db)
    extras = _read_extras(db.parent / "extras.json")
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
    scene = _scene_of(extras)
    best = extras.get("best", {})
    if scene is not None and best:
        written.append(_plot_best_paths(scene, best, out_dir / "paths.png"))
    adaptations = extras.get("adaptations", [])
    if scene is not None and adaptations:
        written.append(_plot_adaptations(scene, adaptations, out_dir / "adaptation.png"))
    return written


def _read_database(db: Path) -> tuple[list[dict[str, Any]], dict[int, FloatArray]]:
    """The runs and the progress series of the benchmark database ``db`` (opened read-only).

    Raises
    ------
    ParameterError
        On field ``db`` if the file is missing, is no SQLite database, lacks
        a table of :data:`_REQUIRED_TABLES` or has no runs.
    """
    if not db.is_file():
        raise ParameterError("db", str(db), "no such file")
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
        try:
            tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type IN ('table', 'view')")}
            missing = sorted(_REQUIRED_TABLES - tables)
            if missing:
                reason = f"not a benchmark database (no table {', '.join(missing)}; written by 'cbf-ompl bench'?)"
                raise ParameterError("db", str(db), reason)
            runs = _read_runs(con)
            prog = _progress(con)
        finally:
            con.close()
    except sqlite3.DatabaseError as e:
        raise ParameterError("db", str(db), f"not a benchmark database ({e})") from e
    if not runs:
        raise ParameterError("db", str(db), "the benchmark database has no runs")
    return runs, prog


def _read_extras(extras_path: Path) -> dict[str, Any]:
    """The bench's ``extras.json`` sidecar; empty (with a warning) when missing, unreadable or not an object."""
    if not extras_path.is_file():
        return {}
    try:
        loaded = json.loads(extras_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        log.warning("ignoring unreadable %s (%s): no path or tree figures", extras_path, e)
        return {}
    if not isinstance(loaded, dict):
        log.warning("ignoring %s: not a JSON object", extras_path)
        return {}
    return loaded


def _plot_best_paths(scene: Scene, best: dict[str, Any], out: Path) -> Path:
    """One panel per planner: its best path and tree over the scene (at most three panels a row)."""
    n = len(best)
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig = new_figure(5.0 * cols, 5.0 * rows)
    for k, (name, b) in enumerate(sorted(best.items())):
        ax = fig.add_subplot(rows, cols, k + 1)
        draw_scene(ax, scene)
        cost = b.get("cost")
        label = f"{cost:.2f} m" if cost is not None else "no path"
        _draw_tree_and_path(ax, b.get("tree", []), b.get("path", []), f"C{k % 10}", label)
        ax.set_title(_planner_label(name), fontsize="medium")
        if b.get("path"):
            ax.legend(loc="upper left", fontsize="small")
    return _save(fig, out)


def _scene_of(extras: dict[str, Any]) -> Scene | None:
    data = extras.get("scene")
    if data is None:
        return None
    try:
        return Scene.from_dict(data)
    except Exception:  # noqa: BLE001 - a stale sidecar only loses the scene plots
        log.warning("could not rebuild the scene from extras.json; skipping scene figures")
        return None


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
    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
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
