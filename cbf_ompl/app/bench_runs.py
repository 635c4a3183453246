"""One benchmark run: one planner, one seed, one ``ompl.tools.Benchmark``, one log.

A bench is a list of :class:`RunTask` s. :func:`run_one` runs a task as its
own ``ompl.tools.Benchmark`` (one planner, ``runCount=1``) on a setup that
is built once per process (and thread) and scene, completes the recorded run
in place (OMPL notes §6) and saves the log at once, through a temporary file
renamed into place. A process killed at any moment therefore leaves every
finished run as a complete log and never a truncated one; that is what lets
a bench that ends early (a signal, a dead worker) keep every finished run.

The recorded run is completed by a
:class:`~cbf_ompl.app.bench_instrument.RunRecorder`, the same one
:func:`~cbf_ompl.app.user_benchmark.instrument_benchmark` gives a user's
Benchmark (our planners' columns, progress series and settings; the
independent safety check and the path metrics for every planner; stock
planners' first solution time). Benchmark's own simplification is off (it
would straighten our planners' paths). Seeds and package versions go to the
experiment's ``setup`` text (:func:`run_information`) and the planners'
settings, never to experiment parameters: Planner Arena 1.0.1 takes every
extra experiments column for a problem parameter and its Progress page then
fails.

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

from .bench_instrument import OUR_PROPERTIES, RunRecorder
from .memory import release_free_memory

__all__ = [
    "OUR_PROPERTIES",
    "RUN_SEED",
    "RunResult",
    "RunTask",
    "planner_settings",
    "release_contexts",
    "run_information",
    "run_one",
]

log = logging.getLogger(__name__)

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
    #: A moving scene's space-time horizon [s] (None: the setups' default).
    horizon: float | None = None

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


def run_information(task: RunTask, versions: dict[str, str | None]) -> str:
    """Text appended to a run's experiment ``setup``: the seeds and the package versions.

    Kept out of the experiment parameters, which Planner Arena 1.0.1 takes
    for problem parameters (its Progress page then fails on them). The same
    text goes into logs written by OMPL's Benchmark and into the record of a
    crashed run.
    """
    lines = ["", "cbf-ompl run information:", f"  shard seed = {int(task.seed)}", f"  run seed = {task.run_seed}"]
    lines += [f"  {name} version = {v or 'none'}" for name, v in versions.items()]
    return "\n".join(lines) + "\n"


def planner_settings(
    task: RunTask, versions: dict[str, str | None], robot_values: Mapping[str, Any] | None = None
) -> dict[str, str]:
    """Common properties we add to every planner's recorded data (its Planner Arena configuration).

    The registry name, seed, versions and ``robot.name = value`` for every
    robot parameter (``robot_values``, by default those of the task's
    robot). Our planners' own parameters (``name = value``, as OMPL's
    Benchmark writes a stock planner's ``ParamSet`` itself) come from the
    :class:`~cbf_ompl.app.bench_instrument.RunRecorder`, in the same format.
    """
    from .planner_params import config_entries
    from ..geometry.builtin_scenes import load_scene
    from ..robots import robot_for_scene
    from .planners import get_spec

    if robot_values is None:
        robot_values = robot_for_scene(task.robot, load_scene(task.scene), **dict(task.robot_params)).params()
    settings = {"registry name VARCHAR(64)": get_spec(task.planner).name, "seed INTEGER": str(int(task.seed))}
    settings.update({f"{name} version VARCHAR(32)": v or "none" for name, v in versions.items()})
    settings.update(config_entries({}, robot_values))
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
    key = (task.scene, task.robot, task.robot_params, task.kind, task.horizon)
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

    from ..ompl_edge.propagator import CbfQpPropagator
    from ..robots import robot_for_scene
    from ..geometry.builtin_scenes import load_scene
    from ..ompl_edge.setups import seed_ompl, setup_parts
    from .plan import package_versions
    from .planners import make_setup

    ou.setLogLevel(ou.LOG_ERROR)
    scene = load_scene(task.scene)
    robot = robot_for_scene(task.robot, scene, **dict(task.robot_params))
    seed_ompl(task.seed)
    # run_benchmark checked the problem of every scene before making the tasks.
    setup = make_setup(task.kind, scene, robot, cbf=True, check=False, horizon=task.horizon)
    parts = setup_parts(setup)
    plain_prop = None
    if task.kind == "control":
        assert parts.propagator is not None
        # One control setup serves oc.RRT with and without the CBF filter:
        # the pre-run event swaps the propagator (si is shared by all runs).
        plain_prop = CbfQpPropagator(
            scene, robot, settings=parts.propagator.settings, cbf=False, state_space=parts.state_space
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

    from ..ompl_edge.setups import seed_ompl
    from .planners import get_spec

    ctx = _context(task)
    ps = get_spec(task.planner)
    params = dict(task.planner_params)
    # Seeded before the planner is allocated: stock planners keep the
    # generator they make then, ours draw from OMPL's RNG in solve.
    seed_ompl(task.run_seed)
    bench = ot.Benchmark(ctx.setup, task.experiment)
    bench.addPlannerAllocator(lambda si_: ps.make_planner(si_, ctx.scene, ctx.robot, params))
    # No experiment parameters (see the module docstring).
    hooks = _RunHooks(ctx, ps, task)
    recorder = RunRecorder(
        ctx.scene, ctx.robot, propagator=hooks.propagator, before_run=hooks.before, after_run=hooks.after
    )
    bench.setPreRunEvent(recorder.pre)
    bench.setPostRunEvent(recorder.post)
    req = ot.Request(
        maxTime=task.time_limit,
        maxMem=8192.0,
        runCount=1,
        # Stock planners' progress samples, as dense as ours (see planner._PROGRESS_PERIOD).
        timeBetweenUpdates=0.01,
        displayProgress=False,
        saveConsoleOutput=False,
        simplify=False,
    )
    try:
        bench.benchmark(req)
        exp = bench.getRecordedExperimentData()
        recorder.apply(exp, planner_settings(task, ctx.versions, ctx.robot.params()))
        for pl in exp.planners:
            # OMPL's log gives every experiment the process's first seed
            # (ou.RNG.getSeed() does not follow later setSeed calls).
            for run in pl.runs:
                run[RUN_SEED] = str(task.run_seed)
        exp.setupInfo = exp.setupInfo + run_information(task, ctx.versions)
        del exp
        _save_log(bench, task.log_path)
    finally:
        # Benchmark's events close over the setup: drop every reference here
        # (release_contexts collects what is left before the interpreter
        # exits, so nanobind reports no leak). No gc.collect() per run: it
        # cost more than a short run.
        bench.setPreRunEvent(_noop_pre)
        bench.setPostRunEvent(_noop_post)
        del bench, recorder
        # The run's tree and buffers are gone: give their heap pages back (a
        # worker runs thousands of these; cbf_ompl.app.memory).
        release_free_memory()
    return RunResult(
        log=str(task.log_path),
        name=hooks.name,
        best=hooks.best,
        adaptations=hooks.adaptations,
        scene=ctx.scene.to_dict(),
    )


def _save_log(bench: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    # Written under a temporary name and renamed, so that a run killed
    # while saving never leaves a truncated *.log to be merged.
    tmp = path.with_name(path.name + ".tmp")
    bench.saveResultsToFile(str(tmp))
    os.replace(tmp, path)


class _RunHooks:
    """The bench's own part of a run's events: seeding, propagator choice, best path and adaptations."""

    def __init__(self, ctx: _Context, ps: Any, task: RunTask) -> None:
        self.ctx, self.ps, self.task = ctx, ps, task
        self.prop: Any = None
        self.name = ps.label
        self.best: dict[str, Any] | None = None
        self.adaptations: list[dict[str, Any]] = []

    def before(self, planner: Any) -> None:
        from ..ompl_edge.setups import seed_ompl

        del planner
        seed_ompl(self.task.run_seed)
        self.prop = None
        if self.task.kind == "control" and not self.ps.ours:
            # One control setup serves oc.RRT with and without the CBF filter.
            self.prop = self.ctx.cbf_prop if self.ps.cbf_propagator else self.ctx.plain_prop
            self.ctx.setup.setStatePropagator(self.prop)

    def propagator(self, planner: Any) -> Any:
        """The propagator whose QP solves the run counts (stock control planners only)."""
        del planner
        return self.prop

    def after(self, planner: Any, states: np.ndarray | None) -> None:
        from .plan import path_length

        self.name = planner.getName()
        if self.ps.ours:
            self._keep_adaptations(planner)
        if states is None or not len(states):
            return
        robot = self.ctx.robot
        cost = path_length(states, robot)
        if cost < self.ctx.best_cost.get(self.name, math.inf):
            self.ctx.best_cost[self.name] = cost
            path = robot.position(np.asarray(states, dtype=float)).tolist()
            self.best = {"cost": cost, "path": path, "tree": _tree(planner, self.ps, self.ctx)}

    def _keep_adaptations(self, planner: Any) -> None:
        vss = getattr(planner, "sampler", None)
        history = getattr(vss, "history", None) if vss is not None else None
        robot = self.ctx.robot
        for a in history or ():
            points = np.asarray(a.points, dtype=float).reshape(-1, robot.state_dim)
            # The kernels are states; the pictures show their reference point
            # (the per-component bandwidth read the same way).
            bandwidth = robot.position(np.asarray(a.bandwidth, dtype=float).reshape(1, -1))[0]
            self.adaptations.append(
                {
                    "points": robot.position(points).tolist(),
                    "weights": np.asarray(a.weights).tolist(),
                    "bandwidth": np.asarray(bandwidth).tolist(),
                    "kl": a.kl,
                    "num_goal_trajectories": int(a.num_goal_trajectories),
                }
            )


def _noop_pre(planner: Any) -> None:
    del planner


def _noop_post(planner: Any, run: Any) -> None:
    del planner, run


def _tree(planner: Any, ps: Any, ctx: _Context) -> list[list[list[float]]]:
    from ompl import base as ob

    edges: list[list[list[float]]] = []
    if ps.ours:
        parents = planner.tree_parents()
        for i in range(1, min(len(parents), _MAX_TREE_EDGES)):
            e = planner.edge_trajectory(i)
            if e is not None:
                pts = ctx.robot.position(np.asarray(e[0], dtype=float))
                edges.append(pts[:: max(1, len(pts) // 8)].tolist() + [pts[-1].tolist()])
        return edges
    pd = ob.PlannerData(ctx.si)
    planner.getPlannerData(pd)
    n = min(pd.numVertices(), _MAX_TREE_EDGES)
    from ..ompl_edge.spacetime import StateReader, is_space_time

    space = ctx.si.getStateSpace()
    if is_space_time(space):
        # Space-time (moving scenes): the robot's component, read through a copy.
        reader = StateReader(space)
        points = [ctx.robot.position_ompl(reader(pd.getVertex(i).getState())[0]) for i in range(pd.numVertices())]
    else:
        points = [ctx.robot.position_ompl(pd.getVertex(i).getState()) for i in range(pd.numVertices())]
    for i in range(n):
        for j in pd.getEdges(i):
            edges.append([list(points[i]), list(points[int(j)])])
    return edges
