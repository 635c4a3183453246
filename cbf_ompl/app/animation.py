"""Animations of a plan over time (``plan --plot run.gif`` / ``run.mp4``).

Each frame shows the robot (its disc, or ball, of ``robot_radius`` at the
reference point) where the path puts it at the frame's time and every
obstacle where the scene's motion puts it then
(:meth:`~cbf_ompl.geometry.scene.Scene.obstacles_at`). Between two states the
robot moves linearly in time (the segment semantics of the planners and of
OMPL's space-time interpolation). The robot is drawn red in a frame where it
touches an obstacle at that time (checked by ``scene.snapshot(t)``, the
scene's own free-space test), which is what a path planned as if the
obstacles stood still looks like.

Frames are spaced evenly over ``[0, T]`` (``T`` the path's last time) at
``fps`` frames per second of real time; a longer plan is played faster so
that there are at most ``max_frames`` frames. Frames are streamed to the
writer one by one: a ``.gif`` is written by matplotlib's Pillow writer with
every frame reduced to its own 256-colour palette when it is grabbed (a
third of the memory of the RGB frames the writer otherwise holds until it
writes the file); an ``.mp4`` by the ffmpeg writer, which pipes each
frame to ``ffmpeg`` and holds none.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import ParameterError
from ..geometry.scene import Scene
from .plotting_moving import DEFAULT_HORIZON, positions_at

__all__ = [
    "ANIMATION_SUFFIXES",
    "MAX_FRAMES",
    "animate_plan",
    "check_animation_output",
    "check_plot_output",
    "frame_times",
    "plot_suffixes",
    "write_plan_picture",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: File extensions that animate (the writer is chosen by them).
ANIMATION_SUFFIXES: tuple[str, ...] = (".gif", ".mp4")
#: The most frames an animation has (a longer plan plays faster).
MAX_FRAMES = 200
# Mesh points per direction of a moving 3-D surface (redrawn every frame).
_MESH_3D = 14
_MOVING_FACE = (1.0, 0.5, 0.05)


def check_animation_output(field: str, path: Path) -> None:
    """Fail early unless ``path`` is a ``.gif``, or an ``.mp4`` with ffmpeg installed.

    Raises
    ------
    ParameterError
        On ``field`` for another extension, or for ``.mp4`` when matplotlib
        finds no ``ffmpeg`` (``matplotlib.animation.writers.is_available``).
    """
    suffix = Path(path).suffix.lower()
    if suffix not in ANIMATION_SUFFIXES:
        what = f"extension {suffix!r}" if suffix else "no extension"
        raise ParameterError(field, str(path), f"{what}; an animation is one of {', '.join(ANIMATION_SUFFIXES)}")
    if suffix == ".mp4":
        from matplotlib import animation

        if not animation.writers.is_available("ffmpeg"):
            raise ParameterError(field, str(path), "writing .mp4 needs ffmpeg on the PATH, which was not found; "
                                 "install ffmpeg or write a .gif")


def _check_frames(fps: Any, max_frames: Any) -> tuple[float, int]:
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not (math.isfinite(fps) and 0 < fps <= 60):
        raise ParameterError("fps", fps, "expected frames per second in (0, 60]")
    if isinstance(max_frames, bool) or not isinstance(max_frames, int) or not 1 <= max_frames <= MAX_FRAMES:
        raise ParameterError("max_frames", max_frames, f"expected an integer in [1, {MAX_FRAMES}]")
    return float(fps), int(max_frames)


def frame_times(t_end: float, fps: float = 10.0, max_frames: int = MAX_FRAMES) -> FloatArray:
    """The frames' times over ``[0, t_end]``: ``fps`` a second of plan time, at most ``max_frames``.

    The first frame is at 0 and the last at ``t_end`` exactly (one frame
    at 0 for ``max_frames = 1`` or a path without duration).
    """
    fps, max_frames = _check_frames(fps, max_frames)
    if not (math.isfinite(t_end) and t_end > 0.0):
        return np.zeros(1)
    n = min(max(int(math.floor(t_end * fps + 1e-9)) + 1, 2), max_frames)
    return np.linspace(0.0, float(t_end), n)


@dataclasses.dataclass
class _Frame:
    """What one frame needs: the scene, the path and its times."""

    scene: Scene
    points: FloatArray
    times: FloatArray
    title: str

    def robot_at(self, t: float) -> FloatArray | None:
        if len(self.points) == 0:
            return None
        return positions_at(self.points, self.times, t)[0]

    def collides(self, p: FloatArray | None, t: float) -> bool:
        if p is None:
            return False
        return not bool(self.scene.snapshot(t).is_free(p[None, :])[0])


def _static_part(scene: Scene) -> Scene:
    """The scene without its moving obstacles (drawn once, under every frame)."""
    if not scene.is_moving:
        return scene
    keep = [i for i in range(len(scene.obstacles)) if scene.motion(i) is None]
    return dataclasses.replace(scene, obstacles=tuple(scene.obstacles[i] for i in keep), motions=())


def _moving_indices(scene: Scene) -> list[int]:
    return [i for i in range(len(scene.obstacles)) if scene.motion(i) is not None]


class _Frames2D:
    """A 2-D scene's figure and its per-frame update: moving outlines shifted by their offsets."""

    def __init__(self, fig: Any, frame: _Frame) -> None:
        from matplotlib.collections import PolyCollection
        from matplotlib.patches import Circle

        from .plotting import draw_scene, inflated_outline

        self.frame = frame
        scene = frame.scene
        self.ax = fig.add_subplot(1, 1, 1)
        draw_scene(self.ax, _static_part(scene))
        self.moving = _moving_indices(scene)
        bare = [np.asarray(scene.obstacles[i].outline(), dtype=float) for i in self.moving]
        r = scene.robot_radius
        grown = [inflated_outline(scene.obstacles[i], r, scene.inflation) if r > 0 else b
                 for i, b in zip(self.moving, bare)]
        self.bare0, self.grown0 = bare, grown
        self.grown = PolyCollection(grown, facecolors=(1.0, 0.85, 0.7), edgecolors=(0.8, 0.45, 0.1), linewidths=0.8)
        self.bare = PolyCollection(bare, facecolors=_MOVING_FACE, edgecolors="none")
        self.ax.add_collection(self.grown)
        self.ax.add_collection(self.bare)
        pts = frame.points
        if len(pts):
            self.ax.plot(pts[:, 0], pts[:, 1], color="0.45", linewidth=1.0, linestyle="--", zorder=3)
        (self.done,) = self.ax.plot([], [], color="tab:blue", linewidth=2.0, zorder=4)
        self.robot = Circle((0.0, 0.0), max(r, 0.05), facecolor="tab:blue", edgecolor="black", linewidth=0.8,
                            alpha=0.85, zorder=5, visible=False)
        self.ax.add_patch(self.robot)

    def update(self, t: float) -> None:
        scene, frame = self.frame.scene, self.frame
        offsets = [scene.motion(i).offset(t) for i in self.moving]  # type: ignore[union-attr]
        self.grown.set_verts([g + o for g, o in zip(self.grown0, offsets)])
        self.bare.set_verts([b + o for b, o in zip(self.bare0, offsets)])
        p = frame.robot_at(t)
        if p is not None:
            k = int(np.searchsorted(frame.times, t, side="right"))
            trail = np.vstack([frame.points[:k], p[None, :]])
            self.done.set_data(trail[:, 0], trail[:, 1])
            self.robot.center = (float(p[0]), float(p[1]))
            self.robot.set_facecolor("tab:red" if frame.collides(p, t) else "tab:blue")
            self.robot.set_visible(True)
        self.ax.set_title(f"{frame.title}   t = {t:6.2f} s", fontsize="medium")


class _Frames3D:
    """A 3-D scene's figure (3-D view and top view) and its per-frame update."""

    def __init__(self, fig: Any, frame: _Frame) -> None:
        from matplotlib.collections import PolyCollection
        from matplotlib.patches import Circle

        from .plotting3d import convex_hull_xy, scene_panels, shape_mesh_points

        self.frame = frame
        scene = frame.scene
        ((self.ax3, self.ax_top),) = scene_panels(fig, _static_part(scene))
        fig.suptitle(f"{frame.title}; robot radius {scene.robot_radius:g} m", fontsize="medium")
        self.moving = _moving_indices(scene)
        self.shadow0 = [convex_hull_xy(shape_mesh_points(scene.obstacles[i], _MESH_3D)) for i in self.moving]
        self.shadows = PolyCollection(self.shadow0, facecolors=_MOVING_FACE, edgecolors="0.35", linewidths=0.5,
                                      alpha=0.55)
        self.ax_top.add_collection(self.shadows)
        pts = frame.points
        if len(pts):
            self.ax3.plot(pts[:, 0], pts[:, 1], pts[:, 2], color="0.45", linewidth=1.0, linestyle="--", zorder=4)
            self.ax_top.plot(pts[:, 0], pts[:, 1], color="0.45", linewidth=1.0, linestyle="--")
        r = max(scene.robot_radius, 0.05)
        self.robot_top = Circle((0.0, 0.0), r, facecolor="tab:blue", edgecolor="black", linewidth=0.8, zorder=5,
                                visible=False)
        self.ax_top.add_patch(self.robot_top)
        self.dynamic: list[Any] = []

    def update(self, t: float) -> None:
        from .plotting3d import _mesh, top_view

        scene, frame = self.frame.scene, self.frame
        for artist in self.dynamic:
            artist.remove()
        self.dynamic = []
        offsets = [scene.motion(i).offset(t) for i in self.moving]  # type: ignore[union-attr]
        self.shadows.set_verts([s + top_view(o) for s, o in zip(self.shadow0, offsets)])
        for ob in (scene.obstacles_at(t)[i] for i in self.moving):
            kind, mesh = _mesh(ob, _MESH_3D)
            if kind == "grid":
                self.dynamic.append(self.ax3.plot_surface(*mesh, color=_MOVING_FACE, alpha=0.35, linewidth=0,
                                                          shade=True, zorder=2))
            else:
                from mpl_toolkits.mplot3d.art3d import Poly3DCollection

                coll = Poly3DCollection(list(mesh), facecolors=_MOVING_FACE, alpha=0.4, zorder=2)
                self.ax3.add_collection3d(coll)
                self.dynamic.append(coll)
        p = frame.robot_at(t)
        if p is not None:
            colour = "tab:red" if frame.collides(p, t) else "tab:blue"
            ball = _ball(p, max(scene.robot_radius, 0.05))
            self.dynamic.append(self.ax3.plot_surface(*ball, color=colour, alpha=0.95, linewidth=0, zorder=6))
            self.robot_top.center = (float(p[0]), float(p[1]))
            self.robot_top.set_facecolor(colour)
            self.robot_top.set_visible(True)
        for artist in self.dynamic:
            artist.set_clip_on(False)
        self.ax_top.set_title(f"top view (x-y)   t = {t:6.2f} s", fontsize="medium")


def _ball(c: FloatArray, r: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    u, v = np.meshgrid(np.linspace(0.0, 2.0 * math.pi, 12), np.linspace(0.0, math.pi, 7))
    return c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v), c[2] + r * np.cos(v)


def _figure(scene: Scene) -> Any:
    from .plotting import new_figure

    if scene.dim == 3:
        return new_figure(12.0, 5.0)
    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
    aspect = (y_hi - y_lo) / max(x_hi - x_lo, 1e-12)
    return new_figure(8.0, float(np.clip(8.0 * aspect + 1.0, 2.5, 8.0)))


def _writer(out: Path, fps: float) -> Any:
    from matplotlib import animation

    if out.suffix.lower() == ".mp4":
        return animation.FFMpegWriter(fps=fps)
    return _palette_writer_class()(fps=fps)


def _palette_writer_class() -> Any:
    from matplotlib.animation import PillowWriter
    from PIL import Image

    class PalettePillowWriter(PillowWriter):  # type: ignore[misc]
        """Matplotlib's Pillow writer holding each frame as 256 colours (1 byte a pixel, not 4)."""

        def grab_frame(self, **savefig_kwargs: Any) -> None:
            super().grab_frame(**savefig_kwargs)
            # A palette per frame: one shared palette (the first frame's) lacks
            # colours that appear later, such as the red of a collision.
            self._frames[-1] = self._frames[-1].convert("RGB").quantize(colors=256, dither=Image.Dither.NONE)

    return PalettePillowWriter


def animate_plan(
    scene: Scene,
    states: ArrayLike,
    times: ArrayLike,
    robot: Any,
    out: Path,
    *,
    fps: float = 10.0,
    max_frames: int = MAX_FRAMES,
    dpi: int = 80,
    title: str | None = None,
    field: str = "out",
) -> Path:
    """Write an animation of a plan: the robot along ``states`` at ``times``, the obstacles where they are then.

    Parameters
    ----------
    scene
        The scene (2-D or 3-D, moving or static).
    states
        ``(L, n)`` path states (empty: the obstacles alone, over
        :data:`~cbf_ompl.app.plotting_moving.DEFAULT_HORIZON`).
    times
        ``(L,)`` the time of each state [s], non-decreasing from 0 (a plan's:
        :func:`~cbf_ompl.app.plotting_moving.times_from_durations`).
    robot
        Gives the reference point, ``robot.position(states)``.
    out
        ``.gif`` (Pillow) or ``.mp4`` (ffmpeg).
    fps, max_frames
        Frames per second of plan time, in ``(0, 60]``; at most this many
        frames (``<= MAX_FRAMES``; a longer plan is played faster).
    dpi
        Pixels per inch of the frames (the 2-D figure is 8 in wide).
    title
        Shown above a 2-D scene (default: the scene's name).
    field
        The name ``out`` is reported under in errors (the CLI's ``--plot``).

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ParameterError
        On ``field`` for a wrong extension, a missing ffmpeg (``.mp4``) or an
        unwritable file; on ``"times"`` for times that do not fit the states;
        on ``fps`` / ``max_frames`` / ``dpi`` out of range.
    """
    out = Path(out)
    check_animation_output(field, out)
    fps, max_frames = _check_frames(fps, max_frames)
    if isinstance(dpi, bool) or not isinstance(dpi, int) or not 20 <= dpi <= 300:
        raise ParameterError("dpi", dpi, "expected an integer in [20, 300]")
    q = np.asarray(states, dtype=float)
    points = np.asarray(robot.position(q), dtype=float) if len(q) else np.zeros((0, scene.dim))
    ts = _check_times(times, len(points))
    t_end = float(ts[-1]) if len(ts) and ts[-1] > 0.0 else (DEFAULT_HORIZON if scene.is_moving else 0.0)
    when = frame_times(t_end, fps, max_frames)
    frame = _Frame(scene, points, ts, title if title is not None else scene.name)
    fig = _figure(scene)
    frames = _Frames3D(fig, frame) if scene.dim == 3 else _Frames2D(fig, frame)
    if scene.dim == 2:
        from matplotlib.layout_engine import TightLayoutEngine

        # Laid out once, without attaching an engine: Figure.tight_layout leaves
        # one set, and with any engine savefig draws every frame twice.
        TightLayoutEngine().execute(fig)
    writer = _writer(out, fps)
    log.info("animating %d frames over %.3g s of plan time into %s", len(when), t_end, out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with writer.saving(fig, str(out), dpi):
            for t in when:
                frames.update(float(t))
                writer.grab_frame()
    except OSError as e:
        raise ParameterError(field, str(out), f"cannot write the animation: {e.strerror or e}") from e
    log.info("wrote %s", out)
    return out


def _check_times(times: ArrayLike, n: int) -> FloatArray:
    ts = np.asarray(times, dtype=float).reshape(-1)
    if len(ts) != n:
        raise ParameterError("times", f"{len(ts)} times", f"expected one per path state ({n})")
    if n and (not np.all(np.isfinite(ts)) or np.any(np.diff(ts) < 0.0) or ts[0] < 0.0):
        raise ParameterError("times", ts.tolist()[:8], "expected finite times >= 0 that do not decrease")
    return ts


def plot_suffixes() -> list[str]:
    """The extensions ``plan --plot`` takes: matplotlib's still formats and :data:`ANIMATION_SUFFIXES`."""
    from .cli_options import figure_suffixes

    return sorted({*figure_suffixes(), *ANIMATION_SUFFIXES})


def check_plot_output(field: str, path: Path) -> None:
    """Fail before planning if ``path`` cannot take a plan's picture: its extension, ffmpeg for ``.mp4``, its folder.

    Raises
    ------
    ParameterError
        On ``field`` (:func:`~cbf_ompl.app.cli_options.check_output_file`,
        :func:`check_animation_output`).
    """
    from .cli_options import check_output_file

    check_output_file(field, Path(path), plot_suffixes())
    if Path(path).suffix.lower() in ANIMATION_SUFFIXES:
        check_animation_output(field, Path(path))


def write_plan_picture(scene: Scene, robot: Any, result: Any, out: Path, *, field: str = "--plot") -> Path:
    """``plan --plot``: an animation for ``.gif`` / ``.mp4``, else the still figure (:func:`~cbf_ompl.app.plotting.plot_plan`).

    The times of the path are the plan's own when its record carries them
    (``"times"``, or ``"durations"`` by the time rule), otherwise the robot
    drives the path at its top speed (:func:`~cbf_ompl.app.plotting_moving.plan_times`;
    logged on a moving scene).
    """
    from .plotting import plot_plan
    from .plotting_moving import plan_times

    rec = result.record
    states = np.asarray(result.path, dtype=float)
    points = robot.position(states) if len(states) else None
    times, own = plan_times(rec, points if points is not None else np.zeros((0, scene.dim)), robot)
    if points is not None and not own and scene.is_moving:
        log.warning("the path carries no times (its planner did not plan in time): "
                    "drawn as driven at the robot's top speed v_max")
    if Path(out).suffix.lower() in ANIMATION_SUFFIXES:
        title = f"{rec['planner']} / {rec['robot']} / {rec['scene']}"
        return animate_plan(scene, states, times, robot, out, title=title, field=field)
    return plot_plan(scene, rec, result.tree, out, path=points, times=times if points is not None else None)
