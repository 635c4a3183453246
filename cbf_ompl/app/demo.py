"""A first look: Adaptive CBF-RRT* against OMPL's RRT* on the ``paper`` scene.

:func:`run_demo` plans for the unicycle on the built-in paper-like scene
(circles and ellipses) twice, with the same seed and time limit:

- **Adaptive CBF-RRT*** (ours, :class:`~cbf_ompl.planning.planner.CBFRRTstar` with
  the cross-entropy sampler) on the geometric setup: every tree edge is an
  integrated, input-bounded unicycle trajectory certified safe by the
  CBF-QP, so the path can be executed as it is;
- **og.RRTstar** on the same setup (same free space, same path-length
  objective): straight segments that ignore the unicycle's dynamics, a
  lower bound on what any feasible path can achieve, not a competitor on
  equal terms: the point of the comparison is how close a path that the
  unicycle can actually drive gets to it.

It returns a comparison and draws both trees and paths::

    from pathlib import Path
    from cbf_ompl.app.demo import run_demo
    summary = run_demo(Path("demo.png"))
    summary["planners"]["Adaptive CBF-RRT*"]["cost"]
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..exceptions import ParameterError
from ..robots import Robot, make_robot
from ..geometry.builtin_scenes import load_scene
from ..geometry.scene import Scene
from .plan import PlanResult, check_time_limit, plan_once

__all__ = [
    "DEMO_PLANNERS",
    "DEMO_ROBOT",
    "DEMO_SCENE",
    "run_demo",
]

#: Demo label -> registry name (:mod:`cbf_ompl.app.planners`).
DEMO_PLANNERS: dict[str, str] = {"Adaptive CBF-RRT*": "adaptive-cbf-rrtstar", "RRT*": "rrtstar"}

#: The demo's built-in scene and robot.
DEMO_SCENE = "paper"
DEMO_ROBOT = "unicycle"
_COLORS = {"Adaptive CBF-RRT*": "tab:blue", "RRT*": "tab:orange"}
# Record fields shown in the summary, in this order.
_FIELDS = (
    "status",
    "solved",
    "cost",
    "time",
    "first_solution_time",
    "first_solution_vertices",
    "vertices",
    "iterations",
    "qp_solves",
    "min_barrier",
    "unsafe_states",
)


def _draw(scene: Scene, robot: Robot, results: dict[str, PlanResult], out: Path, title: str) -> None:
    from .plotting import draw_scene, new_figure

    fig = new_figure(13.0, 6.5)
    for k, (label, res) in enumerate(results.items()):
        ax = fig.add_subplot(1, len(results), k + 1)
        draw_scene(ax, scene)
        from matplotlib.collections import LineCollection

        segs = [e for e in res.tree if len(e) >= 2]
        if segs:
            ax.add_collection(LineCollection(segs, colors="0.6", linewidths=0.4, alpha=0.6))
        rec = res.record
        if len(res.path):
            tag = "" if rec["solved"] else ", approximate"
            points = robot.position(res.path)
            ax.plot(
                points[:, 0],
                points[:, 1],
                color=_COLORS.get(label),
                linewidth=2.0,
                label=f"{rec['cost']:.2f} m, min h {rec['min_barrier']:.2g}{tag}",
            )
            ax.legend(loc="upper left", fontsize="small")
        ax.set_title(f"{label}: {rec['vertices']} vertices in {rec['time']:.1f} s", fontsize="medium")
    fig.suptitle(title)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def run_demo(
    out: Path,
    time_limit: float = 5.0,
    seed: int = 1,
    *,
    params: Mapping[str, Mapping[str, Any]] | None = None,
    robot_params: Mapping[str, Any] | None = None,
    start: Sequence[float] | None = None,
    goal: Sequence[float] | None = None,
) -> dict[str, Any]:
    """Plan with Adaptive CBF-RRT* and og.RRTstar for the unicycle on ``paper`` and draw both.

    Parameters
    ----------
    out
        Image file to write (format from the extension, e.g. ``.png``);
        missing parent directories are created.
    time_limit
        Planning time per planner [s], default 5 (both planners use all of
        it: they keep improving their path).
    seed
        OMPL seed, a positive integer, default 1.
    params
        Registry planner name (the values of :data:`DEMO_PLANNERS`) ->
        that planner's parameters (OMPL names for og.RRTstar).
    robot_params
        Keyword parameters of the unicycle (:func:`cbf_ompl.robots.make_robot`).
    start, goal
        Replace the scene's start and goal centre
        (:meth:`cbf_ompl.geometry.scene.Scene.with_start_goal`).

    Returns
    -------
    dict
        ``scene``, ``robot``, ``time_limit``, ``seed``, ``figure`` (the path
        written), ``planners`` (for ``"Adaptive CBF-RRT*"`` and ``"RRT*"``
        the fields of :func:`cbf_ompl.app.plan.plan_once`'s record without the
        path: status, solved, cost [m], time, first-solution time and
        vertices, vertices, iterations, QP solves, minimum barrier and
        unsafe states, and ``params``, the given parameters, if any), and
        ``cost_ratio``: our cost over RRT*'s (None unless both solved); with
        ``robot_params``, ``start`` or ``goal`` also those. All values are
        plain scalars, lists and strings.

    Raises
    ------
    ParameterError
        If matplotlib is missing (field ``"out"``), or ``time_limit``,
        ``seed``, a planner or robot parameter is invalid.
    SceneError
        If ``start`` or ``goal`` is not a free position of the scene.
    """
    out = Path(out)
    _check_matplotlib(out)
    check_time_limit(time_limit, "time_limit")
    params = dict(params or {})
    scene, robot = _demo_problem(robot_params, start, goal)
    results = {
        label: plan_once(scene, robot, name, float(time_limit), seed, params=params.get(name))
        for label, name in DEMO_PLANNERS.items()
    }
    _draw(scene, robot, results, out, f"Adaptive CBF-RRT* vs RRT*, {robot.name}, scene '{scene.name}' (seed {seed})")
    summary: dict[str, Any] = {
        "scene": scene.name,
        "robot": robot.name,
        "time_limit": float(time_limit),
        "seed": int(seed),
        "figure": str(out),
        **_compare(results, params),
    }
    if robot_params:
        summary["robot_params"] = dict(robot_params)
    if start is not None or goal is not None:
        summary["start"] = scene.start_state(robot.state_dim).tolist()
        summary["goal"] = list(scene.goal)
    return summary


def _check_matplotlib(out: Path) -> None:
    """Fail on field ``out`` before planning if matplotlib, which draws the picture, is missing."""
    try:
        import matplotlib  # noqa: F401 - only checking that it is installed
    except ImportError as e:
        raise ParameterError("out", str(out), "plotting needs matplotlib: pip install cbf-ompl[plot]") from e


def _demo_problem(
    robot_params: Mapping[str, Any] | None, start: Sequence[float] | None, goal: Sequence[float] | None
) -> tuple[Scene, Robot]:
    """The demo scene (with ``start``/``goal`` replaced) and robot, checked to pose a problem together."""
    scene = load_scene(DEMO_SCENE)
    if start is not None or goal is not None:
        scene = scene.with_start_goal(start, goal)
    robot = make_robot(DEMO_ROBOT, **dict(robot_params or {}))
    scene.check_problem(robot.state_dim)
    return scene, robot


def _compare(results: Mapping[str, PlanResult], params: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """``planners`` (label -> the :data:`_FIELDS` of its record, plus ``params`` when given) and ``cost_ratio``.

    The ratio is our cost over RRT*'s, None unless both found an exact path.
    """
    planners = {label: {k: res.record[k] for k in _FIELDS} for label, res in results.items()}
    for label, name in DEMO_PLANNERS.items():
        if params.get(name):
            planners[label]["params"] = dict(params[name])
    ours, stock = planners["Adaptive CBF-RRT*"], planners["RRT*"]
    ratio = ours["cost"] / stock["cost"] if ours["solved"] and stock["solved"] and stock["cost"] else None
    return {"planners": planners, "cost_ratio": ratio}
