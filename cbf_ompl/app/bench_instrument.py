r"""Complete the runs of an ``ompl.tools.Benchmark``: one place for ``bench`` and for users.

OMPL's Benchmark records only its built-in fields for a Python planner
(``graph states`` 0, no best cost, no progress series, no settings), and the
``run`` its post-run event receives is a copy (OMPL notes §6). A
:class:`RunRecorder` therefore collects, in the pre- and post-run events,
what each run produced, and :meth:`RunRecorder.apply` writes it into the
Benchmark's recorded experiment data in place (``exp.planners[i].runs[j]``
are references), before the log is saved:

- for our planners (:class:`~cbf_ompl.planning.planner.CBFRRTstar`): best cost, graph
  states and motions, iterations, first solution time and vertices, QP
  solves, a progress series (time, best cost, iterations, vertices) and the
  planner's settings;
- for every planner: the independent check of
  :func:`~cbf_ompl.app.verify.verify_path` (``unsafe states``, ``unsafe
  segments``, ``unsafe inputs`` for control paths), ``min barrier``, and the
  comparable path metrics of :mod:`cbf_ompl.app.metrics` (``solution
  smoothness`` and ``solution clearance`` replace OMPL's values; ``solution
  total turning``, ``solution max curvature`` and ``solution path length``,
  the arc length in metres also for control paths, are added);
- stock planners also get ``first solution time`` (from their best-cost
  series, or the run time of a solved non-optimizing run).

``cbf-ompl bench`` (:func:`cbf_ompl.app.bench_runs.run_one`) drives a recorder
with its own hooks. :func:`~cbf_ompl.app.user_benchmark.instrument_benchmark`
does the same for a user's Benchmark in one call; it also takes over OMPL's
path simplification (see there).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "METRIC_PROPERTIES",
    "OUR_PROPERTIES",
    "RunRecorder",
    "STOCK_PROPERTIES",
    "is_ours",
    "planner_settings",
    "stock_first_solution",
    "times_of",
    "trajectory_of",
]

log = logging.getLogger(__name__)

#: Run properties written into our planners' recorded runs.
OUR_PROPERTIES = (
    "best cost REAL",
    "cem iterations INTEGER",
    "density converged vertices INTEGER",
    "first solution time REAL",
    "first solution vertices INTEGER",
    "graph motions INTEGER",
    "graph states INTEGER",
    "iterations INTEGER",
    "kl at stop REAL",
    "min barrier REAL",
    "qp solves INTEGER",
    "unsafe inputs INTEGER",
    "unsafe segments INTEGER",
    "unsafe states INTEGER",
)
#: Run properties added to stock planners' runs (from the independent check).
STOCK_PROPERTIES = (
    "min barrier REAL",
    "unsafe inputs INTEGER",
    "unsafe segments INTEGER",
    "unsafe states INTEGER",
)
#: Path metrics written for every planner (:mod:`cbf_ompl.app.metrics`).
METRIC_PROPERTIES = (
    "solution clearance REAL",
    "solution max curvature REAL",
    "solution path length REAL",
    "solution smoothness REAL",
    "solution total turning REAL",
)
# Columns OMPL's Benchmark writes after simplifying a geometric solution.
_SIMPLIFIED = (
    "simplification time REAL",
    "simplified correct solution BOOLEAN",
    "simplified correct solution strict BOOLEAN",
    "simplified solution clearance REAL",
    "simplified solution length REAL",
    "simplified solution segments INTEGER",
    "simplified solution smoothness REAL",
    "simplified solution total turning REAL",
    "simplified solution max curvature REAL",
    "simplified solution path length REAL",
)


def is_ours(planner: Any) -> bool:
    """Whether ``planner`` is one of ours (a :class:`~cbf_ompl.planning.planner.CBFRRTstar`), which counts for itself."""
    from ..planning.planner import CBFRRTstar

    return isinstance(planner, CBFRRTstar)


def _is_control(planner: Any) -> bool:
    from ompl import control as oc

    return isinstance(planner.getSpaceInformation(), oc.SpaceInformation)


def planner_settings(planner: Any) -> dict[str, str]:
    """Our planner's parameters as OMPL ``common`` entries (``name = value``, as ``ParamSet.getParams``)."""
    from .planner_params import config_entries, planner_param_values

    return config_entries(planner_param_values(planner), {})


def _metric_props(states: np.ndarray, scene: Any, robot: Any, prefix: str = "solution") -> dict[str, str]:
    from .metrics import path_metrics

    m = path_metrics(states, scene, robot=robot)
    return {
        f"{prefix} smoothness REAL": repr(m.smoothness),
        f"{prefix} clearance REAL": repr(m.clearance),
        f"{prefix} total turning REAL": repr(m.total_turning),
        f"{prefix} max curvature REAL": repr(m.max_curvature),
        # The reference point's arc length [m], for every planner: OMPL's
        # "solution length" of a control path is its duration [s].
        f"{prefix} path length REAL": repr(m.length),
    }


def _copy_path(path: Any, control: bool) -> Any:
    from ompl import control as oc
    from ompl import geometric as og

    return oc.PathControl(path) if control else og.PathGeometric(path)


def trajectory_of(path: Any, robot: Any, control: bool, space_time: Any = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Dense states of an OMPL solution path and, for a control path, the input of each step.

    ``space_time``: the ``ob.SpaceTimeStateSpace`` of a geometric path on a
    moving scene (None otherwise); the robot's state is then its component 0.
    """
    from ompl import control as oc

    controls = None
    if control:
        path = oc.PathControl(path)
        path.interpolate()
        controls = np.asarray(
            [robot.control_from_ompl(path.getControl(i)) for i in range(path.getControlCount())], dtype=float
        ).reshape(-1, robot.control_dim)
    if space_time is not None and not control:
        from ..ompl_edge.spacetime import StateReader

        # Read through a copy: the wrappers of path states may have another type (StateReader).
        reader = StateReader(space_time)
        rows = [reader.read(robot, path.getState(i))[0] for i in range(path.getStateCount())]
    else:
        rows = [robot.state_from_ompl(path.getState(i)) for i in range(path.getStateCount())]
    return np.asarray(rows, dtype=float).reshape(-1, robot.state_dim), controls


def timed_control_trajectory(path: Any, robot: Any, space_time: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(states, controls, times)`` of a control path in a moving scene's space-time control setup.

    The path is copied and interpolated (one propagation step per state);
    the states and their time components are read through a scratch copy
    (:class:`~cbf_ompl.ompl_edge.spacetime.StateReader`).
    """
    from ompl import control as oc

    from ..ompl_edge.spacetime import StateReader

    path = oc.PathControl(path)
    path.interpolate()
    reader = StateReader(space_time)
    rows, times = [], []
    for i in range(path.getStateCount()):
        q, t = reader.read(robot, path.getState(i))
        rows.append(q)
        times.append(t)
    controls = np.asarray(
        [robot.control_from_ompl(path.getControl(i)) for i in range(path.getControlCount())], dtype=float
    ).reshape(-1, robot.control_dim)
    states = np.asarray(rows, dtype=float).reshape(-1, robot.state_dim)
    return states, controls, np.asarray(times, dtype=float)


def _space_time_of(planner: Any) -> Any:
    """The planner's ``ob.SpaceTimeStateSpace``, or None (PathGeometric has no getSpaceInformation() on the wheel)."""
    from ..ompl_edge.spacetime import is_space_time

    space = planner.getSpaceInformation().getStateSpace()
    return space if is_space_time(space) else None


def times_of(path: Any, space_time: Any) -> np.ndarray:
    """The time component of every state of a geometric path in ``space_time``."""
    from ..ompl_edge.spacetime import StateReader, state_time

    reader = StateReader(space_time)
    return np.asarray([state_time(reader(path.getState(i))) for i in range(path.getStateCount())], dtype=float)


@dataclass
class RunRecorder:
    """Collects what every run of a Benchmark produced and writes it into the recorded data.

    Parameters
    ----------
    scene, robot
        The problem; None to take them from the first of our planners seen
        (stock planners' runs are then checked when :meth:`apply` runs).
    propagator
        ``planner -> CbfQpPropagator or None``: the propagator a control run
        uses, whose QP solves are counted (reset in :meth:`pre`).
    before_run, after_run
        Optional hooks: ``before_run(planner)`` at the start of :meth:`pre`,
        ``after_run(planner, states)`` with the run's dense path (or None).
    simplify
        Also simplify each geometric solution (see :func:`instrument_benchmark`).
    simplify_ours
        With ``simplify``, simplify our planners' solutions (dynamics-aware); else leave them.
    """

    scene: Any = None
    robot: Any = None
    propagator: Callable[[Any], Any] | None = None
    before_run: Callable[[Any], None] | None = None
    after_run: Callable[[Any, np.ndarray | None], None] | None = None
    simplify: bool = False
    #: With ``simplify``: our planners' solutions are simplified dynamics-aware (else not at all).
    simplify_ours: bool = True
    #: Planner name -> one entry per recorded run: ``props``, ``progress`` and, until applied, the path.
    rows: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    _prop: Any = None

    def clear(self) -> None:
        """Forget the collected runs (after :meth:`apply`, before the next Benchmark)."""
        self.rows.clear()

    def pre(self, planner: Any) -> None:
        """Pre-run event: never raises (an escaping exception aborts Benchmark)."""
        try:
            if self.before_run is not None:
                self.before_run(planner)
            self._prop = self.propagator(planner) if self.propagator is not None else None
            if self._prop is not None:
                self._prop.reset_counters()
        except Exception:  # noqa: BLE001 - an escaping exception aborts Benchmark
            log.exception("pre-run event failed")

    def post(self, planner: Any, run: Any) -> None:
        """Post-run event: records the run; never raises."""
        del run  # a copy: edits would be lost (see apply)
        states = None
        try:
            states = self._record(planner)
        except Exception:  # noqa: BLE001 - an escaping exception aborts Benchmark
            log.exception("post-run event failed")
            self.rows.setdefault(planner.getName(), []).append({"props": {}, "progress": [], "ours": False})
        try:
            if self.after_run is not None:
                self.after_run(planner, states)
        except Exception:  # noqa: BLE001
            log.exception("post-run hook failed")

    def _record(self, planner: Any) -> np.ndarray | None:
        ours, control = is_ours(planner), _is_control(planner)
        if ours and self.scene is None:
            self.scene, self.robot = planner.scene, planner.robot
        # "nan" is read as NULL by readBenchmarkLog, so every run carries
        # every column (present in the database even if no run solved).
        props = {k: "nan" for k in (*(OUR_PROPERTIES if ours else STOCK_PROPERTIES), *METRIC_PROPERTIES)}
        if not ours and control:
            props["qp solves INTEGER"] = "nan"
        progress: list[dict[str, str]] = []
        states = controls = times = None
        space_time = _space_time_of(planner)
        # A moving scene's control setup: every planner's path is its reported oc.PathControl
        # (ours may run later than its tree: cbf_ompl.ompl_edge.control_path).
        timed_control = control and space_time is not None
        if ours:
            stats = planner.statistics()
            props.update(_our_statistics(stats))
            progress = planner.progress_ompl()
        if ours and timed_control:
            pdef = planner.getProblemDefinition()
            if math.isfinite(stats["best_cost"]) and pdef.hasExactSolution():
                states, controls, times = timed_control_trajectory(pdef.getSolutionPath(), planner.robot, space_time)
        elif ours:
            if math.isfinite(stats["best_cost"]):
                traj = planner.solution_trajectory()
                if traj is not None:
                    states, controls = traj[0], (traj[1] if control else None)
                    from ..ompl_edge.spacetime import path_times

                    times = path_times(traj[2])
        else:
            pdef = planner.getProblemDefinition()
            if pdef.hasExactSolution() and self.robot is not None and timed_control:
                states, controls, times = timed_control_trajectory(pdef.getSolutionPath(), self.robot, space_time)
            elif pdef.hasExactSolution() and self.robot is not None:
                states, controls = trajectory_of(pdef.getSolutionPath(), self.robot, control, space_time)
                times = times_of(pdef.getSolutionPath(), space_time) if space_time is not None else None
            elif pdef.hasExactSolution():
                # A copy (the run's path is simplified in place, then freed),
                # converted in apply once a planner of ours gave the robot.
                states = _copy_path(pdef.getSolutionPath(), control)
            if self._prop is not None:
                props["qp solves INTEGER"] = str(int(self._prop.counters()["qp_solves"]))
        entry: dict[str, Any] = {"props": props, "progress": progress, "ours": ours, "control": control}
        if ours:
            entry["settings"] = planner_settings(planner)
        if self.simplify and not control and states is not None and (self.simplify_ours or not ours):
            props.update(self._simplified(planner, ours))
        entry["path"] = (states, controls)
        entry["times"] = times
        entry["space_time"] = space_time
        self.rows.setdefault(planner.getName(), []).append(entry)
        if self.scene is not None and isinstance(states, np.ndarray):
            self._check(entry)
        return states if isinstance(states, np.ndarray) else None

    def _simplified(self, planner: Any, ours: bool) -> dict[str, str]:
        """Simplify the run's solution: dynamics-aware for ours, OMPL's simplifier for stock planners."""
        from ompl import base as ob
        from ompl import geometric as og

        from ..ompl_edge.simplify import append_states, simplify_planner_solution

        t0 = time.perf_counter()
        pdef = planner.getProblemDefinition()
        si = planner.getSpaceInformation()
        if ours:
            states = simplify_planner_solution(planner)
            path = append_states(og.PathGeometric(si), si, planner.robot, states)
        else:
            path = pdef.getSolutionPath()
            og.PathSimplifier(si, pdef.getGoal(), pdef.getOptimizationObjective()).simplify(
                path, ob.plannerNonTerminatingCondition()
            )
            space_time = _space_time_of(planner)
            states = trajectory_of(path, self.robot, False, space_time)[0] if self.robot is not None else None
        used = time.perf_counter() - t0
        props = {k: "nan" for k in _SIMPLIFIED}
        props["simplification time REAL"] = repr(used)
        props["simplified solution length REAL"] = repr(float(path.length()))
        props["simplified solution segments INTEGER"] = str(max(0, path.getStateCount() - 1))
        props["simplified correct solution BOOLEAN"] = str(int(bool(path.check())))
        props["simplified correct solution strict BOOLEAN"] = props["simplified correct solution BOOLEAN"]
        scene = self.scene if self.scene is not None else getattr(planner, "scene", None)
        if states is not None and scene is not None:
            # The clearance is a static distance: not defined for a moving scene.
            props.update(_metric_props(states, scene.snapshot(0.0), self.robot, "simplified solution"))
            if scene.is_moving:
                props["simplified solution clearance REAL"] = "nan"
        return props

    def _check(self, entry: dict[str, Any]) -> None:
        """Independent check, barrier minimum and metrics of a recorded path (then dropped)."""
        from .plan import dense_polyline
        from .verify import verify_path

        states, controls = entry.pop("path", (None, None))
        times = entry.pop("times", None)
        if not isinstance(states, np.ndarray):
            if states is None or self.robot is None:
                return
            space_time = entry.get("space_time")
            if space_time is not None and entry["control"]:
                states, controls, times = timed_control_trajectory(states, self.robot, space_time)
            else:
                if space_time is not None:
                    times = times_of(states, space_time)
                states, controls = trajectory_of(states, self.robot, entry["control"], space_time)
        if not len(states):
            return
        props = entry["props"]
        if self.scene.is_moving:
            self._check_at_times(props, states, times)
            return
        if controls is not None and len(controls) != len(states) - 1:
            controls = None  # not one input per step: check the states only
        report = verify_path(states, self.scene, self.robot, controls)
        props["unsafe states INTEGER"] = str(report.unsafe_states)
        props["unsafe segments INTEGER"] = str(report.unsafe_segments)
        if controls is not None:
            props["unsafe inputs INTEGER"] = str(report.unsafe_inputs)
        points = self.robot.position(states)
        props["min barrier REAL"] = repr(float(self.scene.min_barrier(dense_polyline(points)).min()))
        props.update(_metric_props(states, self.scene, self.robot))

    def _check_at_times(self, props: dict[str, str], states: np.ndarray, times: np.ndarray | None) -> None:
        """A moving scene's checks at the path's own times (the static clearance is NaN)."""
        from ..ompl_edge.spacetime import verify_at_times

        if times is None:
            # Only planners that plan without time lack them, and they refuse moving scenes.
            self.scene.require_static("a benchmark path check without times")
        bad_states, bad_segments, min_value = verify_at_times(self.scene, self.robot, states, times)
        props["unsafe states INTEGER"] = str(bad_states)
        props["unsafe segments INTEGER"] = str(bad_segments)
        props["min barrier REAL"] = repr(min_value)
        props.update(_metric_props(states, self.scene.snapshot(0.0), self.robot))
        props["solution clearance REAL"] = "nan"

    def apply(self, exp: Any, common: dict[str, str] | None = None) -> None:
        """Write the collected runs into ``exp`` (``bench.getRecordedExperimentData()``) in place.

        Parameters
        ----------
        exp
            The Benchmark's recorded experiment.
        common
            Extra planner settings written for every planner (e.g. seed, versions).
        """
        from ..planning.planner import CBFRRTstar

        for pl in exp.planners:
            name = pl.name.split("_", 1)[1]
            rows = self.rows.get(name, [])
            for e in rows:
                if "path" in e and self.scene is not None:
                    try:
                        self._check(e)
                    except Exception:  # noqa: BLE001 - a path we cannot read costs its columns, not the log
                        log.warning("could not check a recorded %s path; its columns stay empty", name, exc_info=True)
                        e.pop("path", None)
            # exp.planners[i].runs[j] are references into the C++ data, unlike
            # the copy the post-run event sees.
            for run, e in zip(pl.runs, rows):
                for k, v in e["props"].items():
                    run[k] = v
            for k, v in (common or {}).items():
                pl.common[k] = v
            if rows and rows[0].get("ours"):
                for k, v in rows[0].get("settings", {}).items():
                    pl.common[k] = v
                pl.progressPropertyNames = sorted(["time REAL", *CBFRRTstar.progress_properties()])
                pl.runsProgressData = [e["progress"] for e in rows]
            elif rows:
                stock_first_solution(pl)


def _our_statistics(stats: dict[str, Any]) -> dict[str, str]:
    props = {
        "graph states INTEGER": str(int(stats["vertices"])),
        "graph motions INTEGER": str(max(0, int(stats["vertices"]) - 1)),
        "iterations INTEGER": str(int(stats["iterations"])),
        "qp solves INTEGER": str(int(stats["qp_solves"])),
    }
    if math.isfinite(stats["best_cost"]):
        props["best cost REAL"] = repr(float(stats["best_cost"]))
    if stats["first_solution_time"] is not None:
        props["first solution time REAL"] = repr(float(stats["first_solution_time"]))
    if stats["first_solution_vertices"] is not None:
        props["first solution vertices INTEGER"] = str(int(stats["first_solution_vertices"]))
    # The adaptive sampler's CEM record (the paper's §VI claims): iterations, stop, KL at the stop.
    if stats.get("sampler_adaptations") is not None:
        props["cem iterations INTEGER"] = str(int(stats["sampler_adaptations"]))
    if stats.get("density_converged_vertices") is not None:
        props["density converged vertices INTEGER"] = str(int(stats["density_converged_vertices"]))
        if stats.get("sampler_kl") is not None:
            props["kl at stop REAL"] = repr(float(stats["sampler_kl"]))
    return props


def stock_first_solution(pl: Any) -> None:
    """Add ``first solution time`` to a stock planner's recorded runs, in place.

    Optimizing planners (RRT*-family) record a best-cost progress series;
    the first sample with a finite cost bounds the first solution time
    within one progress period. Planners without one stop at their first
    exact solution, so it is the run time of a solved run.
    """
    series = list(pl.runsProgressData)
    for j, run in enumerate(pl.runs):
        d = run.to_dict()
        first: float | None = None
        rows = series[j] if j < len(series) else []
        if rows and "best cost REAL" in rows[0]:
            for row in rows:
                c = row.get("best cost REAL")
                if c is not None and math.isfinite(float(c)):
                    first = float(row["time REAL"])
                    break
        elif str(d.get("solved BOOLEAN", "0")) in ("1", "true") and str(
            d.get("approximate solution BOOLEAN", "0")
        ) in ("0", "false"):
            first = float(d["time REAL"])
        run["first solution time REAL"] = "nan" if first is None else repr(first)
