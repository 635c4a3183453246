"""One benchmark run: one planner, one seed, one ``ompl.tools.Benchmark``, one log.

A bench is a list of :class:`RunTask` s. :func:`run_one` runs a task as its
own ``ompl.tools.Benchmark`` (one planner, ``runCount=1``) on a setup that
is built once per process (and thread) and scene, completes the recorded run
in place (OMPL notes §6) and saves the log at once, through a temporary file
renamed into place. A process killed at any moment therefore leaves every
finished run as a complete log and never a truncated one; that is what lets
a bench that ends early (a signal, a dead worker) keep every finished run.

Our planners are pure Python, so Benchmark records only its built-in fields
for them; the completion adds best cost, graph states and motions,
iterations, first solution time and vertices, QP solves, minimum barrier,
unsafe states, segments and inputs (the independent check of
:func:`cbf_ompl.verify.verify_path`) and a progress series. Stock planners
keep OMPL's columns; every run also gets the unsafe counts from the same
check.

Run ``j`` of a scene and kind is seeded with ``seed + j`` before its planner
is allocated, so the same run gets the same seed for every planner (paired
comparison) and in every process, whatever ``--jobs`` or Dask does.
"""

from __future__ import annotations

import gc
import logging
import math
import os
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "OUR_PROPERTIES",
    "RUN_SEED",
    "RunResult",
    "RunTask",
    "experiment_parameters",
    "planner_settings",
    "release_contexts",
    "run_one",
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
_STOCK_PROPERTIES = (
    "min barrier REAL",
    "unsafe inputs INTEGER",
    "unsafe segments INTEGER",
    "unsafe states INTEGER",
)
#: Run property holding the run's own OMPL seed (every run, crashed ones too).
RUN_SEED = "run seed INTEGER"
# Nodes kept per tree in extras.json (best run per planner), to bound its size.
_MAX_TREE_EDGES = 4000


@dataclass(frozen=True)
class RunTask:
    """One run to do: a planner on a scene, robot and setup kind, with its run index.

    Picklable (plain values only), so it travels to worker processes and
    Dask workers.
    """

    scene: str
    robot: str
    kind: str
    planner: str
    #: Index of the run among all runs of this scene and kind.
    run: int
    #: Seed of the scene and kind; run ``j`` is seeded with ``seed + j``.
    seed: int
    time_limit: float
    log_dir: str
    #: The planner's parameters (OMPL names for stock planners), as ``(name, value)`` pairs.
    planner_params: tuple[tuple[str, Any], ...] = ()
    #: Keyword parameters of the robot, as ``(name, value)`` pairs.
    robot_params: tuple[tuple[str, Any], ...] = ()

    @property
    def experiment(self) -> str:
        """Experiment name, shared by all runs of a scene and kind (one problem in Planner Arena)."""
        return f"{Path(self.scene).stem}-{self.robot}-{self.kind}"

    @property
    def run_seed(self) -> int:
        """The OMPL seed of this run."""
        return self.seed + self.run

    @property
    def label(self) -> str:
        """The planner's recorded name, as Benchmark writes it (``geometric_RRT``)."""
        from .planners import get_spec

        return f"{self.kind}_{get_spec(self.planner).label}"

    @property
    def log_path(self) -> Path:
        """Where the run's log is saved."""
        from .planners import get_spec

        return Path(self.log_dir) / f"{self.experiment}-run{self.run:04d}-{get_spec(self.planner).label}.log"

    def describe(self) -> str:
        """``planner run j (seed s) on experiment`` for messages."""
        return f"{self.planner} run {self.run} (seed {self.run_seed}) on {self.experiment}"


@dataclass
class RunResult:
    """What a finished run hands back (JSON-ready)."""

    log: str
    #: The planner's name as it recorded itself (keys of ``best``).
    name: str
    #: ``{"cost", "path", "tree"}`` when this run improved its process's best path, else None.
    best: dict[str, Any] | None = None
    adaptations: list[dict[str, Any]] = field(default_factory=list)
    scene: dict[str, Any] | None = None
    #: True when an earlier attempt at this run was lost with its (Dask) worker.
    retried: bool = False


def experiment_parameters(task: RunTask, versions: dict[str, str | None]) -> list[tuple[str, str, str]]:
    """Experiment properties of a run's log, as ``(name, type, value)``.

    The same list goes into logs written by OMPL's Benchmark and into the
    record of a crashed run, so both land in the same database columns.
    """
    params = [("shard_seed", "INTEGER", str(int(task.seed)))]
    params += [(f"{name.replace('-', '_')}_version", "VARCHAR(32)", v or "none") for name, v in versions.items()]
    return params


def planner_settings(
    task: RunTask,
    versions: dict[str, str | None],
    planner_values: Mapping[str, Any] | None = None,
    robot_values: Mapping[str, Any] | None = None,
) -> dict[str, str]:
    """Common properties we add to a planner's recorded data (its Planner Arena configuration).

    Besides the registry name, seed and versions: ``name = value`` for
    every entry of ``planner_values`` (every parameter of our planner, as
    OMPL's Benchmark writes a stock planner's ``ParamSet`` itself) and
    ``robot.name = value`` for every robot parameter (``robot_values``, by
    default those of the task's robot).
    """
    from .planner_params import config_entries
    from .planners import get_spec
    from .robots import make_robot

    if robot_values is None:
        robot_values = make_robot(task.robot, **dict(task.robot_params)).params()
    settings = {"registry name VARCHAR(64)": get_spec(task.planner).name, "seed INTEGER": str(int(task.seed))}
    settings.update({f"{name} version VARCHAR(32)": v or "none" for name, v in versions.items()})
    settings.update(config_entries(planner_values or {}, robot_values))
    return settings


@dataclass
class _Context:
    """What every run of a scene, robot and kind shares in one process."""

    scene: Any
    robot: Any
    setup: Any
    si: Any
    cbf_prop: Any
    plain_prop: Any
    versions: dict[str, str | None]
    #: Best path cost so far per planner name in this process (to send trees only when they improve).
    best_cost: dict[str, float] = field(default_factory=dict)


# One cache per thread: a Dask worker may run tasks on several threads, and
# an OMPL setup must not be shared by two runs at once.
_CONTEXTS = threading.local()


def _context(task: RunTask) -> _Context:
    cache: dict[tuple[Any, ...], _Context] = getattr(_CONTEXTS, "cache", None) or {}
    _CONTEXTS.cache = cache
    key = (task.scene, task.robot, task.robot_params, task.kind)
    if key not in cache:
        cache[key] = _build_context(task)
    return cache[key]


def release_contexts() -> None:
    """Drop this thread's cached setups (before the interpreter exits, so nanobind reports no leak)."""
    cache = getattr(_CONTEXTS, "cache", None)
    if cache:
        cache.clear()
    gc.collect()


def _build_context(task: RunTask) -> _Context:
    from ompl import util as ou

    from .plan import package_versions
    from .planners import make_setup
    from .propagator import CbfQpPropagator
    from .robots import make_robot
    from .scene import load_scene
    from .setups import seed_ompl, setup_parts

    ou.setLogLevel(ou.LOG_ERROR)
    scene = load_scene(task.scene)
    robot = make_robot(task.robot, **dict(task.robot_params))
    seed_ompl(task.seed)
    setup = make_setup(task.kind, scene, robot, cbf=True)
    parts = setup_parts(setup)
    plain_prop = None
    if task.kind == "control":
        assert parts.propagator is not None
        # One control setup serves oc.RRT with and without the CBF filter:
        # the pre-run event swaps the propagator (si is shared by all runs).
        plain_prop = CbfQpPropagator(
            scene, robot, dt=parts.propagator.dt, cbf=False, state_space=parts.state_space
        )
    return _Context(scene, robot, setup, setup.getSpaceInformation(), parts.propagator, plain_prop, package_versions())


def run_one(task: RunTask) -> RunResult:
    """Run one task as its own Benchmark, complete its run in place and save its log.

    Parameters
    ----------
    task
        The run.

    Returns
    -------
    RunResult
        The log's path and the figures' extras.
    """
    from ompl import tools as ot

    from .planners import get_spec
    from .setups import seed_ompl

    ctx = _context(task)
    ps = get_spec(task.planner)
    params = dict(task.planner_params)
    # Seeded before the planner is allocated: stock planners keep the
    # generator they make then, ours draw from OMPL's RNG in solve.
    seed_ompl(task.run_seed)
    bench = ot.Benchmark(ctx.setup, task.experiment)
    bench.addPlannerAllocator(lambda si_: ps.make_planner(si_, ctx.scene, ctx.robot, params))
    for name, kind, value in experiment_parameters(task, ctx.versions):
        bench.addExperimentParameter(name, kind, value)
    recorder = _Recorder(ctx, ps, task)
    bench.setPreRunEvent(recorder.pre)
    bench.setPostRunEvent(recorder.post)
    req = ot.Request(
        maxTime=task.time_limit,
        maxMem=8192.0,
        runCount=1,
        timeBetweenUpdates=0.05,
        displayProgress=False,
        saveConsoleOutput=False,
        simplify=False,
    )
    try:
        bench.benchmark(req)
        settings = planner_settings(task, ctx.versions, recorder.config, ctx.robot.params())
        _complete_experiment(bench.getRecordedExperimentData(), ps, recorder, settings)
        _save_log(bench, task.log_path)
    finally:
        # Benchmark's events close over the setup: drop every reference here
        # (release_contexts collects what is left before the interpreter
        # exits, so nanobind reports no leak). No gc.collect() per run: it
        # cost more than a short run.
        bench.setPreRunEvent(_noop_pre)
        bench.setPostRunEvent(_noop_post)
        del bench
    return RunResult(
        log=str(task.log_path),
        name=recorder.name,
        best=recorder.best,
        adaptations=recorder.adaptations,
        scene=ctx.scene.to_dict(),
    )


def _save_log(bench: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    # Written under a temporary name and renamed, so that a run killed
    # while saving never leaves a truncated *.log to be merged.
    tmp = path.with_name(path.name + ".tmp")
    bench.saveResultsToFile(str(tmp))
    os.replace(tmp, path)


def _complete_experiment(exp: Any, ps: Any, recorder: _Recorder, settings: dict[str, str]) -> None:
    """Write the recorder's properties and progress into Benchmark's recorded data."""
    for pl in exp.planners:
        # exp.planners[i].runs[j] are references into the C++ data, unlike
        # the copy the post-run event sees.
        for run, e in zip(pl.runs, recorder.rows):
            for k, v in e["props"].items():
                run[k] = v
        for k, v in settings.items():
            pl.common[k] = v
        if ps.ours:
            pl.progressPropertyNames = sorted(["time REAL", *_planner_progress_names()])
            pl.runsProgressData = [e["progress"] for e in recorder.rows]
        else:
            _stock_first_solution(pl, ps)


class _Recorder:
    """Benchmark's pre- and post-run events for one run: seeding, propagator choice, completion."""

    def __init__(self, ctx: _Context, ps: Any, task: RunTask) -> None:
        self.ctx, self.ps, self.task = ctx, ps, task
        self.control = task.kind == "control"
        self.prop: Any = None
        self.rows: list[dict[str, Any]] = []
        self.name = ps.label
        self.best: dict[str, Any] | None = None
        self.adaptations: list[dict[str, Any]] = []
        #: Every parameter value of our planner (OMPL records a stock planner's ParamSet itself).
        self.config: dict[str, Any] = {}

    def pre(self, planner: Any) -> None:
        from .planner_params import planner_param_values
        from .setups import seed_ompl

        try:
            seed_ompl(self.task.run_seed)
            if self.ps.ours:
                self.config = planner_param_values(planner)
            if self.control and not self.ps.ours:
                prop = self.ctx.cbf_prop if self.ps.cbf_propagator else self.ctx.plain_prop
                self.ctx.setup.setStatePropagator(prop)
                self.prop = prop
                prop.reset_counters()
        except Exception:  # noqa: BLE001 - an escaping exception aborts Benchmark
            log.exception("pre-run event failed")

    def post(self, planner: Any, run: Any) -> None:
        del run
        try:
            self.name = planner.getName()
            self.rows.append(self._record(planner))
        except Exception:  # noqa: BLE001 - an escaping exception aborts Benchmark
            log.exception("post-run event failed")
            self.rows.append({"props": {}, "progress": []})

    def _record(self, planner: Any) -> dict[str, Any]:
        ps, ctx = self.ps, self.ctx
        # "nan" is read as NULL by readBenchmarkLog, so every run carries
        # every column (present in the database even if no run solved).
        props: dict[str, str] = {k: "nan" for k in (OUR_PROPERTIES if ps.ours else _STOCK_PROPERTIES)}
        # OMPL's log gives every experiment the process's first seed
        # (ou.RNG.getSeed() does not follow later setSeed calls).
        props[RUN_SEED] = str(self.task.run_seed)
        if not ps.ours and self.control:
            props["qp solves INTEGER"] = "nan"
        progress: list[dict[str, str]] = []
        states: np.ndarray | None = None
        controls: np.ndarray | None = None
        if ps.ours:
            progress = planner.progress_ompl()
            states, controls = self._ours(planner, props)
        else:
            pdef = planner.getProblemDefinition()
            if pdef.hasExactSolution():
                states, controls = _trajectory_of(pdef.getSolutionPath(), ctx.robot, self.control)
            if self.prop is not None:
                props["qp solves INTEGER"] = str(int(self.prop.counters()["qp_solves"]))
        if states is not None and len(states):
            self._check_path(planner, states, controls, props)
        return {"props": props, "progress": progress}

    def _ours(self, planner: Any, props: dict[str, str]) -> tuple[np.ndarray | None, np.ndarray | None]:
        stats = planner.statistics()
        props["graph states INTEGER"] = str(int(stats["vertices"]))
        props["graph motions INTEGER"] = str(max(0, int(stats["vertices"]) - 1))
        props["iterations INTEGER"] = str(int(stats["iterations"]))
        props["qp solves INTEGER"] = str(int(stats["qp_solves"]))
        if math.isfinite(stats["best_cost"]):
            props["best cost REAL"] = repr(float(stats["best_cost"]))
        if stats["first_solution_time"] is not None:
            props["first solution time REAL"] = repr(float(stats["first_solution_time"]))
        if stats["first_solution_vertices"] is not None:
            props["first solution vertices INTEGER"] = str(int(stats["first_solution_vertices"]))
        _record_cem(props, stats)
        self._keep_adaptations(planner)
        if not math.isfinite(stats["best_cost"]):
            return None, None
        traj = planner.solution_trajectory()
        if traj is None:
            return None, None
        return traj[0], (traj[1] if self.control else None)

    def _keep_adaptations(self, planner: Any) -> None:
        vss = getattr(planner, "sampler", None)
        history = getattr(vss, "history", None) if vss is not None else None
        for a in history or ():
            self.adaptations.append(
                {
                    "points": np.asarray(a.points)[:, :2].tolist(),
                    "weights": np.asarray(a.weights).tolist(),
                    "bandwidth": np.asarray(a.bandwidth)[:2].tolist(),
                    "kl": a.kl,
                    "num_goal_trajectories": int(a.num_goal_trajectories),
                }
            )

    def _check_path(self, planner: Any, states: np.ndarray, controls: np.ndarray | None, props: dict[str, str]) -> None:
        from .plan import dense_polyline, path_length
        from .verify import verify_path

        ctx = self.ctx
        if controls is not None and len(controls) != len(states) - 1:
            controls = None  # not one input per step: check the states only
        report = verify_path(states, ctx.scene, ctx.robot, controls)
        props["unsafe states INTEGER"] = str(report.unsafe_states)
        props["unsafe segments INTEGER"] = str(report.unsafe_segments)
        if controls is not None:
            props["unsafe inputs INTEGER"] = str(report.unsafe_inputs)
        props["min barrier REAL"] = repr(float(ctx.scene.min_barrier(dense_polyline(states[:, :2])).min()))
        cost = path_length(states)
        name = planner.getName()
        if cost < ctx.best_cost.get(name, math.inf):
            ctx.best_cost[name] = cost
            self.best = {"cost": cost, "path": states[:, :2].tolist(), "tree": _tree(planner, self.ps, ctx)}


def _trajectory_of(path: Any, robot: Any, control: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """Dense states of a solution path and, for a control path, the input of each step."""
    from ompl import control as oc

    controls = None
    if control:
        path = oc.PathControl(path)
        path.interpolate()
        controls = np.asarray(
            [robot.control_from_ompl(path.getControl(i)) for i in range(path.getControlCount())], dtype=float
        ).reshape(-1, robot.control_dim)
    rows = [robot.state_from_ompl(path.getState(i)) for i in range(path.getStateCount())]
    return np.asarray(rows, dtype=float).reshape(-1, robot.state_dim), controls


def _noop_pre(planner: Any) -> None:
    del planner


def _noop_post(planner: Any, run: Any) -> None:
    del planner, run


def _stock_first_solution(pl: Any, ps: Any) -> None:
    """Add ``first solution time`` to a stock planner's recorded runs, in place.

    Optimizing planners (RRT*-family) record a best-cost progress series;
    the first sample with a finite cost bounds the first solution time
    within one progress period (0.05 s). Non-optimizing planners stop at
    their first exact solution, so it is the run time of a solved run.
    """
    series = list(pl.runsProgressData) if ps.optimizing else []
    for j, run in enumerate(pl.runs):
        d = run.to_dict()
        first: float | None = None
        if j < len(series):
            for row in series[j]:
                c = row.get("best cost REAL")
                if c is not None and math.isfinite(float(c)):
                    first = float(row["time REAL"])
                    break
        elif not ps.optimizing and str(d.get("solved BOOLEAN", "0")) in ("1", "true") and str(
            d.get("approximate solution BOOLEAN", "0")
        ) in ("0", "false"):
            first = float(d["time REAL"])
        run["first solution time REAL"] = "nan" if first is None else repr(first)


def _planner_progress_names() -> list[str]:
    """Progress property names of our planners (without ``time REAL``)."""
    from .planner import CBFRRTstar

    return CBFRRTstar.progress_properties()


def _tree(planner: Any, ps: Any, ctx: _Context) -> list[list[list[float]]]:
    from ompl import base as ob

    edges: list[list[list[float]]] = []
    if ps.ours:
        parents = planner.tree_parents()
        for i in range(1, min(len(parents), _MAX_TREE_EDGES)):
            e = planner.edge_trajectory(i)
            if e is not None:
                xy = np.asarray(e[0])[:, :2]
                edges.append(xy[:: max(1, len(xy) // 8)].tolist() + [xy[-1].tolist()])
        return edges
    pd = ob.PlannerData(ctx.si)
    planner.getPlannerData(pd)
    n = min(pd.numVertices(), _MAX_TREE_EDGES)
    xy = [ctx.robot.xy_from_ompl(pd.getVertex(i).getState()) for i in range(pd.numVertices())]
    for i in range(n):
        for j in pd.getEdges(i):
            edges.append([list(xy[i]), list(xy[int(j)])])
    return edges


def _record_cem(props: dict[str, str], stats: dict[str, Any]) -> None:
    """The adaptive sampler's CEM record (the paper's §VI claims): iterations, stop, KL at the stop."""
    if stats.get("sampler_adaptations") is not None:
        props["cem iterations INTEGER"] = str(int(stats["sampler_adaptations"]))
    if stats.get("density_converged_vertices") is not None:
        props["density converged vertices INTEGER"] = str(int(stats["density_converged_vertices"]))
        if stats.get("sampler_kl") is not None:
            props["kl at stop REAL"] = repr(float(stats["sampler_kl"]))
