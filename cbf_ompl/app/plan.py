"""One planning run of a named planner, summarised as a JSON-ready record.

:func:`plan_once` builds the setup and planner from the registry
(:mod:`cbf_ompl.app.planners`), seeds OMPL, plans for a time limit and returns a
:class:`PlanResult`: the :attr:`~PlanResult.record` (plain scalars, lists and
strings; the ``plan`` command writes it with ``--json``) and the tree for
drawing.

Stock OMPL planners have no first-solution hook in the Python bindings, so
they are polled: ``setup.solve`` is called in slices of :data:`POLL_PERIOD`
seconds until the first exact solution (C++ planners continue their search
across calls), then, for optimizing planners, once more for the remaining
time. First-solution time and vertex count are therefore accurate to one
slice. Our planners record them themselves and are solved in one call.

A ``stop`` callable (the command line sets one from SIGINT and SIGTERM)
ends a run early with the best path so far and the status
``interrupted``: our planners check it with their termination condition,
stock planners between slices of at most :data:`STOP_PERIOD` seconds.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from ompl import base as ob
from ompl import control as oc

from ..exceptions import ParameterError
from .planner_params import planner_param_values
from ..robots import Robot
from ..geometry.scene import Scene
from ..ompl_edge.setups import setup_parts
from ..ompl_edge.spacetime import StateReader, is_space_time
from .plan_times import METRIC_KEYS, solution_times, timed_checks, timed_control
from .first_solution import FirstSolutionClock
from .memory import release_free_memory
from .metrics import path_metrics
from .planners import PlannerSpec, build, get_spec
from .verify import verify_path

__all__ = [
    "MAX_TIME_LIMIT",
    "PACKAGES",
    "POLL_PERIOD",
    "PlanResult",
    "STOP_PERIOD",
    "check_time_limit",
    "dense_polyline",
    "package_versions",
    "path_length",
    "plan_once",
    "planner_tree",
    "solution_states",
    "solution_times",
]

log = logging.getLogger(__name__)

#: Longest planning time limit [s] (about 31.7 years). OMPL's
#: ``timedPlannerTerminationCondition(t)`` adds ``t`` in int64 nanoseconds to
#: the system clock's time since 1970 and overflows: it is true at once for
#: ``t`` above ``2**63 ns`` minus that time, 7.4e9 s in December 2026 (a run
#: with ``--time 1e10`` planned nothing and reported success).
MAX_TIME_LIMIT = 1e9
#: Slice length [s] for polling stock planners before their first solution.
POLL_PERIOD = 0.05
#: Longest slice [s] of a stock planner's solve after its first solution when a stop can come.
STOP_PERIOD = 0.1
# Spacing [m] of the points at which the barrier minimum of a path is taken:
# geometric paths are straight segments between states, so their end points
# alone would miss the closest approach.
_BARRIER_SPACING = 0.01

FloatArray = NDArray[np.float64]

# Path metrics of the record (cbf_ompl.app.metrics.PathMetrics fields, same names).
_METRIC_KEYS = METRIC_KEYS
# The record's fields that come from the solve itself, in the record's order.
_SOLVE_KEYS = ("time", "first_solution_time", "first_solution_vertices", "vertices", "iterations", "qp_solves")

#: Distributions whose versions a run record carries (reproducibility).
PACKAGES = ("cbf-ompl", "ompl", "numpy", "daqp", "qpsolvers", "proxsuite")


def package_versions() -> dict[str, str | None]:
    """Installed versions of :data:`PACKAGES` (None for one that is not installed).

    Returns
    -------
    dict
        Distribution name -> version string, in :data:`PACKAGES` order.
    """
    from importlib import metadata

    out: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


@dataclass
class PlanResult:
    """What one run produced.

    Attributes
    ----------
    record
        The JSON-ready summary: ``planner``, ``robot``, ``scene``, ``seed``,
        ``time_limit``, ``status`` (OMPL's status string), ``solved`` (an
        exact solution), ``approximate``, ``cost`` (reference-point length
        of the returned path [m], None without a path), ``time`` [s],
        ``first_solution_time`` [s], ``first_solution_vertices``,
        ``vertices``, ``iterations``, ``qp_solves``, ``min_barrier``
        (smallest barrier value along the path, sampled every centimetre),
        ``unsafe_states`` and ``unsafe_segments`` (independent check,
        :func:`cbf_ompl.app.verify.verify_path`), the path metrics of
        :mod:`cbf_ompl.app.metrics` ``smoothness`` (OMPL's formula on the path
        resampled every 0.1 m), ``total_turning`` [rad], ``max_curvature``
        [1/m] and ``clearance`` (robot disc to the nearest obstacle [m];
        None without obstacles), ``versions`` (installed versions of
        :data:`PACKAGES`, see :func:`package_versions`),
        ``planner_params`` (every parameter of the planner with its value,
        as OMPL's Benchmark records a planner's configuration),
        ``robot_params``, ``start`` (the start state) and ``goal`` (the goal
        centre), ``cem`` (adaptive planners: CEM ``iterations``,
        ``kl_history``, the last ``kl``, ``converged`` and
        ``density_converged_vertices``; None otherwise) and ``path`` (the
        dense states, lists of floats), ``times`` (the time [s] from the
        start of each state of ``path``, :func:`solution_times`: from the
        durations for our planners and control paths, the time component
        in space-time; None for stock geometric planners on a static scene,
        whose paths have no durations). Values that do not apply to a
        planner are None. On a moving scene ``min_barrier``,
        ``unsafe_states`` and ``unsafe_segments`` are taken at the path's
        times (:func:`~cbf_ompl.ompl_edge.spacetime.verify_at_times`) and
        ``clearance`` is None (it is a static distance).
    tree
        Tree edges as ``(K, 2)`` reference-point polylines (for plots).
    path
        ``(L, n)`` dense path states (empty without a path).
    """

    record: dict[str, Any]
    tree: list[FloatArray] = field(default_factory=list)
    path: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))


def path_length(states: FloatArray, robot: Robot) -> float:
    """Length of the reference point's polyline through ``states`` [m]."""
    if len(states) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(robot.position(states), axis=0), axis=1).sum())


def dense_polyline(points: FloatArray, spacing: float = _BARRIER_SPACING) -> FloatArray:
    """Points along the polyline ``points`` (``(L, D)``) at most ``spacing`` apart, vertices included."""
    if len(points) < 2:
        return points
    seg = np.diff(points, axis=0)
    counts = np.maximum(np.ceil(np.linalg.norm(seg, axis=1) / spacing).astype(np.int64), 1)
    idx = np.repeat(np.arange(len(seg)), counts)
    t = (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)) / np.repeat(counts, counts)
    return np.vstack([points[idx] + t[:, None] * seg[idx], points[-1:]])


def solution_states(setup: Any, planner: Any, spec: PlannerSpec, robot: Robot) -> FloatArray:
    """Dense ``(L, n)`` states of the setup's solution path (exact or approximate).

    Our planners give every integration state of their edges; control paths
    are re-propagated step by step (``PathControl.interpolate``); stock
    geometric paths are their states (straight segments between them). In a
    moving scene's control setup our planner's path is its reported
    ``oc.PathControl`` too, whose times may be later than the tree's
    (:func:`~cbf_ompl.app.plan_times.timed_control`).
    """
    if not setup.haveSolutionPath():
        return np.zeros((0, robot.state_dim))
    if spec.ours and not timed_control(setup, spec):
        states = planner.solution_states()
        return np.zeros((0, robot.state_dim)) if states is None else np.asarray(states, dtype=float)
    path = setup.getSolutionPath()
    if spec.kind == "control":
        # A copy: interpolate() changes the path, and references into the
        # setup's own path dangle after a later clear().
        path = oc.PathControl(path)
        path.interpolate()
    if is_space_time(setup.getStateSpace()):
        # Read through a copy: the wrappers of path states may have another type (StateReader).
        reader = StateReader(setup.getStateSpace())
        rows = [reader.read(robot, path.getState(i))[0] for i in range(path.getStateCount())]
    else:
        rows = [robot.state_from_ompl(path.getState(i)) for i in range(path.getStateCount())]
    return np.asarray(rows, dtype=float).reshape(-1, robot.state_dim)


def planner_tree(setup: Any, planner: Any, spec: PlannerSpec, robot: Robot) -> list[FloatArray]:
    """Tree edges as ``(K, D)`` reference-point polylines; our planners give the integrated edges."""
    edges: list[FloatArray] = []
    if spec.ours:
        n = len(planner.tree_parents())
        for i in range(1, n):
            e = planner.edge_trajectory(i)
            if e is not None:
                edges.append(np.asarray(robot.position(np.asarray(e[0], dtype=float)), dtype=float))
        return edges
    pd = ob.PlannerData(setup.getSpaceInformation())
    setup.getPlannerData(pd)
    if is_space_time(setup.getStateSpace()):
        reader = StateReader(setup.getStateSpace())
        points = [robot.position_ompl(reader(pd.getVertex(i).getState())[0]) for i in range(pd.numVertices())]
    else:
        points = [robot.position_ompl(pd.getVertex(i).getState()) for i in range(pd.numVertices())]
    pts = np.asarray(points, dtype=float).reshape(-1, robot.workspace_dim)
    for i in range(pd.numVertices()):
        for j in pd.getEdges(i):
            edges.append(np.stack([pts[i], pts[int(j)]]))
    return edges


def _vertex_count(setup: Any) -> int:
    pd = ob.PlannerData(setup.getSpaceInformation())
    setup.getPlannerData(pd)
    return int(pd.numVertices())


def _solve_stock(
    setup: Any, spec: PlannerSpec, time_limit: float, stop: Callable[[], bool] | None = None
) -> dict[str, Any]:
    t0 = time.perf_counter()
    deadline = t0 + time_limit
    status: Any = None
    first_time: float | None = None
    first_vertices: int | None = None
    clock = FirstSolutionClock(setup.getPlanner(), t0)
    # C++ planners hold the interpreter while they solve: a stop is seen between slices.
    later = STOP_PERIOD if stop is not None else math.inf
    while stop is None or not stop():
        remaining = deadline - time.perf_counter()
        if remaining <= 1e-4:
            break
        chunk = min(later, remaining) if first_time is not None else min(POLL_PERIOD, remaining)
        # An optimizing planner's first solution is timed from inside its solve, exactly.
        status = setup.solve(clock.condition(chunk) if clock.active else chunk)
        if _is_final(status):
            # Another slice would fail the same way at once (and oc.RRT logs
            # "There are no valid initial states!" each time, a flood: see
            # DEVELOPERS.md, the oc.RRT INVALID_START row).
            break
        if first_time is None and setup.haveExactSolutionPath():
            first_time = clock.first if clock.first is not None else time.perf_counter() - t0
            first_vertices = _vertex_count(setup)
            if not spec.optimizing:
                break
        elif first_time is not None and chunk >= remaining:
            break
    return {
        "status": str(status) if status is not None else "Timeout",
        "time": time.perf_counter() - t0,
        "first_solution_time": first_time,
        "first_solution_vertices": first_vertices,
    }


#: Statuses after which a stock planner's next slice cannot do better.
_FINAL_STATUSES = ("INVALID_START", "INVALID_GOAL", "UNRECOGNIZED_GOAL_TYPE", "CRASH")


def _is_final(status: Any) -> bool:
    return any(status == getattr(ob.PlannerStatus, name) for name in _FINAL_STATUSES)


def _finite_or_none(value: Any) -> float | None:
    if value is None:
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def _cem_record(stats: dict[str, Any]) -> dict[str, Any] | None:
    """The adaptive sampler's cross-entropy record of a run (None without a sampler)."""
    if stats.get("sampler_adaptations") is None:
        return None
    return {
        "iterations": int(stats["sampler_adaptations"]),
        "kl_history": stats.get("sampler_kl_history"),
        "kl": stats.get("sampler_kl"),
        "converged": bool(stats.get("sampler_converged")),
        "density_converged_vertices": stats.get("density_converged_vertices"),
        "goal_trajectories": stats.get("goal_trajectories"),
    }


def _solve_ours(setup: Any, time_limit: float, stop: Callable[[], bool] | None) -> Any:
    if stop is None:
        return setup.solve(float(time_limit))
    timed = ob.timedPlannerTerminationCondition(float(time_limit))
    # A Python condition without a period is evaluated on the planner's own thread.
    return setup.solve(ob.PlannerTerminationCondition(lambda: stop() or timed()))


def plan_once(
    scene: Scene,
    robot: Robot,
    planner: str,
    time_limit: float,
    seed: int = 1,
    *,
    with_tree: bool = True,
    params: Mapping[str, Any] | None = None,
    stop: Callable[[], bool] | None = None,
    built: tuple[Any, Any] | None = None,
) -> PlanResult:
    """Plan once with a named planner and summarise the run.

    Parameters
    ----------
    scene, robot
        The problem.
    planner
        A name from :func:`cbf_ompl.app.planners.planner_names`.
    time_limit
        Planning time [s], positive and finite.
    seed
        OMPL seed, a positive integer.
    with_tree
        Also collect the tree edges (for plots).
    params
        The planner's parameters (OMPL names for stock planners), see
        :meth:`cbf_ompl.app.planners.PlannerSpec.make_planner`.
    stop
        Checked while planning; once it returns True the run ends with the
        best path so far and the status ``interrupted``.
    built
        The ``(setup, planner)`` that :func:`cbf_ompl.app.planners.build`
        made for this planner, seed and ``params``: then nothing is built
        (nor the problem checked) again here.

    Returns
    -------
    PlanResult
        The run's :attr:`~PlanResult.record` (its fields are listed there),
        the tree edges (with ``with_tree``) and the dense path.

    Raises
    ------
    ParameterError
        For an unknown planner, a non-positive time, an invalid seed or a
        parameter the planner refuses.
    SceneError
        If the scene poses no well-formed problem for the robot.
    """
    spec = get_spec(planner)
    check_time_limit(time_limit)
    setup, obj = built if built is not None else build(planner, scene, robot, seed=seed, params=params)
    settings = planner_param_values(obj)
    log.info("planning with %s for %g s (seed %d)", planner, time_limit, seed)
    solve = _solve_and_count(setup, obj, spec, float(time_limit), stop)
    states = solution_states(setup, obj, spec, robot)
    times = solution_times(setup, obj, spec)
    record: dict[str, Any] = {
        "planner": planner,
        "robot": robot.name,
        "scene": scene.name,
        "seed": int(seed),
        "time_limit": float(time_limit),
        # Checked after the solve: a stop that came during it ends the run early.
        "status": "interrupted" if stop is not None and stop() else solve["status"],
        **_path_record(states, robot, exact=bool(setup.haveExactSolutionPath())),
        **{key: solve[key] for key in _SOLVE_KEYS},
        **_path_checks(states, scene, robot, times),
        "versions": package_versions(),
        "planner_params": settings,
        "robot_params": robot.params(),
        "start": robot.start_state(scene).tolist(),
        "goal": list(scene.goal),
        "cem": solve["cem"],
        "path": states.tolist(),
        "times": None if times is None else times.tolist(),
    }
    tree = planner_tree(setup, obj, spec, robot) if with_tree else []
    # The planner's tree and buffers are freed here; hand their pages back, so
    # that a worker running thousands of plans does not keep its largest run's
    # heap (cbf_ompl.app.memory).
    del setup, obj
    release_free_memory()
    return PlanResult(record=record, tree=tree, path=states)


def check_time_limit(time_limit: Any, field: str = "time") -> None:
    """Check a planning time limit before any work starts.

    Parameters
    ----------
    time_limit
        The value given: must be an int or float (not a bool) in ``(0, MAX_TIME_LIMIT]`` seconds.
    field
        The field named in the error.

    Raises
    ------
    ParameterError
        On ``field`` for any other value.
    """
    if isinstance(time_limit, bool) or not isinstance(time_limit, (int, float)) or not (
        math.isfinite(time_limit) and time_limit > 0.0
    ):
        raise ParameterError(field, time_limit, "must be a positive number of seconds")
    if time_limit > MAX_TIME_LIMIT:
        reason = (
            f"must be at most {MAX_TIME_LIMIT:g} s: OMPL's timed termination condition overflows beyond"
            " about 7e9 s and would stop the planner at once"
        )
        raise ParameterError(field, time_limit, reason)


def _solve_and_count(
    setup: Any, obj: Any, spec: PlannerSpec, time_limit: float, stop: Callable[[], bool] | None
) -> dict[str, Any]:
    """Solve, then read the planner's counters: OMPL's status, times, vertices, iterations, QP solves, CEM.

    Our planners count for themselves (:meth:`CBFRRTstar.statistics`); stock
    planners are polled (:func:`_solve_stock`) and their counters read from
    the planner data, the planner and the setup's propagator.
    """
    if spec.ours:
        t0 = time.perf_counter()
        status = _solve_ours(setup, time_limit, stop)
        elapsed = time.perf_counter() - t0
        stats = obj.statistics()
        first_vertices = stats["first_solution_vertices"]
        return {
            "status": str(status),
            "time": float(elapsed),
            "first_solution_time": _finite_or_none(stats["first_solution_time"]),
            "first_solution_vertices": None if first_vertices is None else int(first_vertices),
            "vertices": int(stats["vertices"]),
            "iterations": int(stats["iterations"]),
            "qp_solves": int(stats["qp_solves"]),
            "cem": _cem_record(stats),
        }
    timing = _solve_stock(setup, spec, time_limit, stop)
    prop = setup_parts(setup).propagator
    first_vertices = timing["first_solution_vertices"]
    return {
        "status": timing["status"],
        "time": float(timing["time"]),
        "first_solution_time": _finite_or_none(timing["first_solution_time"]),
        "first_solution_vertices": None if first_vertices is None else int(first_vertices),
        "vertices": _vertex_count(setup),
        "iterations": int(obj.numIterations()) if hasattr(obj, "numIterations") else None,
        "qp_solves": int(prop.counters()["qp_solves"]) if prop is not None else None,
        "cem": None,
    }


def _path_record(states: FloatArray, robot: Robot, *, exact: bool) -> dict[str, Any]:
    """``solved``, ``approximate`` and ``cost`` (reference-point length [m], None without a path)."""
    has_path = len(states) > 0
    return {
        "solved": exact,
        "approximate": has_path and not exact,
        "cost": path_length(states, robot) if has_path else None,
    }


def _path_checks(states: FloatArray, scene: Scene, robot: Robot, times: FloatArray | None = None) -> dict[str, Any]:
    """Safety and quality of the returned path; every value None without a path.

    ``min_barrier`` is the smallest barrier value on the path sampled every
    :data:`_BARRIER_SPACING` metres, ``unsafe_states`` and ``unsafe_segments``
    come from the independent verifier (:func:`verify_path`), and the
    :data:`_METRIC_KEYS` from :func:`path_metrics` (non-finite values as None).
    """
    checks: dict[str, Any] = {"min_barrier": None, "unsafe_states": None, "unsafe_segments": None}
    checks.update(dict.fromkeys(_METRIC_KEYS))
    if len(states) == 0:
        return checks
    if scene.is_moving:
        return {**checks, **timed_checks(states, scene, robot, times)}
    report = verify_path(states, scene, robot)
    metrics = path_metrics(states, scene, robot=robot)
    checks.update(
        min_barrier=float(scene.min_barrier(dense_polyline(robot.position(states))).min()),
        unsafe_states=report.unsafe_states,
        unsafe_segments=report.unsafe_segments,
        **{key: _finite_or_none(getattr(metrics, key)) for key in _METRIC_KEYS},
    )
    return checks
