"""A first look: RRT versus CBF-RRT for the unicycle on the ``paper`` scene.

:func:`run_demo` plans twice with OMPL's kinodynamic ``oc.RRT`` on the
built-in ``paper`` scene: once with the plain propagator (collisions are
rejected by the validity checker) and once with the
:class:`~cbf_ompl.propagator.CbfQpPropagator` (every propagation step is
filtered by the CBF-QP, which is the CBF-RRT of Yang et al.). It returns a
summary and draws both paths into a figure::

    from pathlib import Path
    from cbf_ompl.demo import run_demo
    summary = run_demo(Path("demo.png"))
    summary["planners"]["CBF-RRT"]["path_length"]
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from ompl import control as oc

from .exceptions import ParameterError
from .robots import Robot, make_robot
from .scene import Scene, load_scene
from .setups import make_control_setup, seed_ompl, setup_parts

__all__ = [
    "DEMO_PLANNERS",
    "run_demo",
]

#: Planner label -> whether its propagator uses the CBF-QP filter.
DEMO_PLANNERS: dict[str, bool] = {"RRT": False, "CBF-RRT": True}

_SCENE = "paper"
_ROBOT = "unicycle"
_COLORS = {"RRT": "tab:orange", "CBF-RRT": "tab:blue"}


def _trajectory_xy(path: Any, robot: Robot) -> np.ndarray:
    """Reference-point positions of a control path at every propagation step, ``(L, 2)``."""
    # The path holds one state per tree motion (up to max_steps propagation
    # steps apart); interpolate() re-propagates each motion step by step
    # (the propagators are deterministic), so length and barrier minimum are
    # taken along the motion rather than along chords between motion ends.
    traj = oc.PathControl(path)
    traj.interpolate()
    xy = [robot.xy_from_ompl(traj.getState(i)) for i in range(traj.getStateCount())]
    return np.asarray(xy, dtype=float).reshape(-1, 2)


def _plan(
    scene: Scene, robot: Robot, label: str, cbf: bool, time_limit: float, seed: int
) -> tuple[dict[str, Any], np.ndarray]:
    """One planner run: its summary (plain scalars) and the trajectory points ``(L, 2)``."""
    seed_ompl(seed)
    setup = make_control_setup(scene, robot, cbf=cbf)
    planner = oc.RRT(setup.getSpaceInformation())
    planner.setName(label)
    setup.setPlanner(planner)
    propagator = setup_parts(setup).propagator
    if propagator is None:  # pragma: no cover - a control setup always has one
        raise RuntimeError("control setup without a propagator")
    t0 = time.perf_counter()
    status = setup.solve(time_limit)
    elapsed = time.perf_counter() - t0
    counters = propagator.counters()  # before interpolation propagates again
    result: dict[str, Any] = {
        "planner": "oc.RRT",
        "propagator": "CBF-QP" if cbf else "plain",
        "status": str(status),
        "solved": bool(setup.haveSolutionPath()),
        "exact": bool(setup.haveExactSolutionPath()),
        "time": elapsed,
        "propagations": counters["calls"],
        "qp_solves": counters["qp_solves"],
        "refused_steps": counters["refused_steps"],
        "propagation_errors": counters["errors"],
        "path_states": 0,
        "trajectory_states": 0,
        "path_length": math.nan,
        "min_barrier": math.nan,
        "goal_distance": math.nan,
    }
    xy = np.zeros((0, 2))
    if result["solved"]:
        path = setup.getSolutionPath()
        result["path_states"] = int(path.getStateCount())
        xy = _trajectory_xy(path, robot)
        result["trajectory_states"] = len(xy)
        result["path_length"] = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
        result["min_barrier"] = float(scene.min_barrier(xy).min())
        result["goal_distance"] = float(math.dist(xy[-1], scene.goal))
    return result, xy


def _draw(
    scene: Scene, planners: dict[str, dict[str, Any]], paths: dict[str, np.ndarray], out: Path, title: str
) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Ellipse, Rectangle

    # A bare Figure on the Agg canvas: no pyplot state, and the caller's
    # interactive backend (if any) is left alone.
    fig = Figure(figsize=(7.0, 7.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
    ax.add_patch(Rectangle((x_lo, y_lo), x_hi - x_lo, y_hi - y_lo, fill=False, edgecolor="black", linewidth=1.5))
    r = scene.robot_radius
    for k, ob in enumerate(scene.obstacles):
        a, b = ob.semi_axes
        ax.add_patch(
            Ellipse(
                ob.center,
                2.0 * (a + r),
                2.0 * (b + r),
                angle=ob.angle_deg,
                facecolor="0.85",
                edgecolor="0.4",
                label="obstacle (inflated)" if k == 0 else None,
            )
        )
        ax.add_patch(Ellipse(ob.center, 2.0 * a, 2.0 * b, angle=ob.angle_deg, facecolor="0.55", edgecolor="none"))
    ax.add_patch(Circle(scene.goal, scene.goal_radius, facecolor="tab:green", alpha=0.35, label="goal disc"))
    ax.plot(*scene.start_xy, marker="o", color="black", linestyle="none", label="start")
    for label, res in planners.items():
        xy = paths[label]
        if len(xy):
            tag = "" if res["exact"] else ", approximate"
            ax.plot(
                xy[:, 0],
                xy[:, 1],
                color=_COLORS.get(label),
                linewidth=1.8,
                label=f"{label}: {res['path_length']:.2f} m, min h {res['min_barrier']:.2g}{tag}",
            )
        else:
            ax.plot([], [], color=_COLORS.get(label), label=f"{label}: no solution")
    margin = 0.03 * max(x_hi - x_lo, y_hi - y_lo)
    ax.set_xlim(x_lo - margin, x_hi + margin)
    ax.set_ylim(y_lo - margin, y_hi + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize="small")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)


def run_demo(out: Path, time_limit: float = 5.0, seed: int = 1) -> dict[str, Any]:
    """Plan with RRT and CBF-RRT for the unicycle on the ``paper`` scene and draw both.

    Each planner is ``oc.RRT`` on :func:`~cbf_ompl.setups.make_control_setup`
    (``dt = 0.05`` s, 1 to 20 steps per motion), run for at most
    ``time_limit`` seconds (RRT stops at its first exact solution), with
    OMPL seeded by ``seed`` before each run.

    Parameters
    ----------
    out
        Image file to write (format from the extension, e.g. ``.png``);
        missing parent directories are created.
    time_limit
        Planning time per planner [s], default 5.
    seed
        OMPL seed, a positive integer, default 1. Runs are reproducible up
        to the time limit's effect (how many iterations fit in it).

    Returns
    -------
    dict
        ``scene``, ``robot``, ``time_limit``, ``seed``, ``figure`` (the path
        written) and ``planners``: for ``"RRT"`` and ``"CBF-RRT"`` a dict
        with ``solved`` / ``exact`` (bools), ``status``, ``time`` [s],
        ``propagations`` (propagator calls during the solve), ``qp_solves``,
        ``refused_steps``, ``path_states`` (states of OMPL's solution path),
        ``trajectory_states``, ``path_length`` [m] and ``min_barrier`` (the
        reference point's polyline through every propagation step, and the
        smallest barrier value (:meth:`~cbf_ompl.scene.Scene.min_barrier`)
        at those points; NaN without a solution) and ``goal_distance`` [m]
        of the path's end from the goal centre. All values are plain
        scalars and strings, ready for printing or JSON.

    Raises
    ------
    ParameterError
        If matplotlib is missing (field ``"out"``), or ``time_limit`` or
        ``seed`` is invalid.

    Notes
    -----
    For the plain RRT only the states at propagation steps are checked
    (that is OMPL's control planning); a positive ``min_barrier`` then does
    not cover the motion between them. CBF-RRT's steps are certified by the
    safety gate, segment by segment.
    """
    out = Path(out)
    try:
        import matplotlib  # noqa: F401 - only checking that it is installed
    except ImportError as e:
        raise ParameterError("out", str(out), "plotting needs matplotlib: pip install cbf-ompl[plot]") from e
    if isinstance(time_limit, bool) or not isinstance(time_limit, (int, float)) or not (
        math.isfinite(time_limit) and time_limit > 0.0
    ):
        raise ParameterError("time_limit", time_limit, "must be a positive number of seconds")
    scene = load_scene(_SCENE)
    robot = make_robot(_ROBOT)
    planners: dict[str, dict[str, Any]] = {}
    paths: dict[str, np.ndarray] = {}
    for label, cbf in DEMO_PLANNERS.items():
        planners[label], paths[label] = _plan(scene, robot, label, cbf, float(time_limit), seed)
    _draw(scene, planners, paths, out, f"oc.RRT vs CBF-RRT, {robot.name}, scene '{scene.name}' (seed {seed})")
    return {
        "scene": scene.name,
        "robot": robot.name,
        "time_limit": float(time_limit),
        "seed": int(seed),
        "figure": str(out),
        "planners": planners,
    }
