"""``cbf-ompl bench``: runs, one shutdown path, one SQLite database.

For every scene, the requested planners are split by setup kind into a
*geometric* experiment (stock ``og`` planners and ours on an
``og.SimpleSetup``) and a *control* experiment (``oc.RRT`` with the plain or
CBF-QP propagator and our planner on an ``oc.SimpleSetup``), because
``og.RRTstar`` inside a control Benchmark crashes (OMPL notes §5). Both use
the scene's validity checker and the path-length objective.

Every run (one planner, one seed) is its own ``ompl.tools.Benchmark`` with
its own log, saved the moment the run ends (:mod:`cbf_ompl.app.bench_runs`);
the runs are done in this process, by supervised worker processes or on
Dask (:mod:`cbf_ompl.app.bench_workers`). Runs of one scene and kind share
their experiment name, so Planner Arena shows them as one problem.

However the bench ends (all runs done; SIGINT to the process group or to
this process only; SIGTERM; a dead worker; a lost Dask worker), it takes
one path: every worker is reaped, each run whose worker died in it gets a
log of its own with OMPL's CRASH status
(:func:`~cbf_ompl.app.bench_database.write_crash_log`), and
``DIR/benchmark.db`` is read from every log there is, with OMPL's own
reader. The summary's ``outcome`` is one line naming what happened and
where the results are.

Seeds and package versions are in each experiment's ``setup`` text and the
planners' settings, never in experiment parameters (Planner Arena 1.0.1
takes those for problem parameters and its Progress page fails on them);
every run carries the path metrics of :mod:`cbf_ompl.app.metrics`.

Beside the database, ``extras.json`` keeps what SQL cannot hold for the
figures: the scene, each planner's best path and tree, and the adaptive
sampler's adaptations.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import signal
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..exceptions import CbfOmplError, Interrupted, ParameterError
from .bench_database import first_solution_times, merge_existing_logs, run_counts, write_crash_log
from .bench_runs import OUR_PROPERTIES, RunResult, RunTask
from .bench_workers import Crash, WorkerError, execute, signal_name, sigterm_ignored, sigterm_raises

__all__ = [
    "GROUP_SEED_STRIDE",
    "OUR_PROPERTIES",
    "RunTask",
    "check_seed_range",
    "group_count",
    "make_tasks",
    "run_benchmark",
    "worker_count",
]

log = logging.getLogger(__name__)

#: Seed offset between the scene-and-kind groups of a bench (a prime, so groups never share seeds).
GROUP_SEED_STRIDE = 100003
# OMPL seeds are 32-bit unsigned; 0 means "seed from the clock".
_MAX_SEED = 2**32 - 1


def check_seed_range(seed: int, runs: int, groups: int) -> None:
    """Check, before the first run, that every run's seed is an OMPL seed.

    Run ``j`` of group ``g`` is seeded with ``seed + GROUP_SEED_STRIDE * g + j``.

    Raises
    ------
    ParameterError
        On field ``"seed"`` if the last run's seed would exceed ``2**32 - 1``.
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 < seed <= _MAX_SEED:
        raise ParameterError("seed", seed, "must be an integer in [1, 2**32)")
    last = seed + GROUP_SEED_STRIDE * (max(groups, 1) - 1) + max(runs, 1) - 1
    if last > _MAX_SEED:
        highest = seed - (last - _MAX_SEED)
        reason = (
            f"the last run would be seeded with {last}, beyond OMPL's 2**32 - 1 = {_MAX_SEED}"
            f" ({runs} runs, {groups} scene and setup groups); use a seed of at most {highest}"
        )
        raise ParameterError("seed", seed, reason)


def group_count(scenes: Sequence[str], planners: Sequence[str]) -> int:
    """How many scene-and-kind groups (experiments) the bench has."""
    from .planners import get_spec

    return len(scenes) * len({get_spec(name).kind for name in planners})


def worker_count(jobs: int, tasks: int) -> int:
    """The worker processes to start: ``jobs``, but no more than the runs or the CPUs this process may use.

    More workers than CPUs only share them (each run's time limit is wall
    time, so they would all plan less); a cap is logged as a warning.
    """
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    count = max(1, min(jobs, tasks, cpus))
    if jobs > cpus and tasks > cpus:
        log.warning("--jobs %d capped at %d, the CPUs this process may use", jobs, cpus)
    return count


def make_tasks(
    scenes: Sequence[str],
    robot: str,
    planners: Sequence[str],
    runs: int,
    time_limit: float,
    seed: int,
    log_dir: Path,
    planner_params: Mapping[str, Mapping[str, Any]] | None = None,
    robot_params: Mapping[str, Any] | None = None,
    horizon: float | None = None,
) -> list[RunTask]:
    """Every run of the benchmark, run index first (so an early end leaves every planner about as many runs).

    Run ``j`` of a scene and kind is seeded with ``group_seed + j``, the
    same for every planner (paired comparison) and whoever runs it.
    ``planner_params`` maps a registry planner name to its parameters and
    ``robot_params`` are the robot's keyword parameters; each task carries
    them as ``(name, value)`` pairs (picklable for spawn workers and Dask),
    and ``horizon``, a moving scene's space-time horizon [s].
    """
    from .planners import get_spec

    per_planner = {name: tuple(dict((planner_params or {}).get(name, {})).items()) for name in planners}
    robot_kw = tuple(dict(robot_params or {}).items())

    kinds: dict[str, list[str]] = {"geometric": [], "control": []}
    for name in planners:
        kinds[get_spec(name).kind].append(name)
    groups = [(scene, kind, names) for scene in scenes for kind, names in kinds.items() if names]
    tasks: list[RunTask] = []
    for g, (scene, kind, names) in enumerate(groups):
        group_seed = seed + GROUP_SEED_STRIDE * g
        for j in range(runs):
            for name in names:
                tasks.append(
                    RunTask(
                        scene,
                        robot,
                        kind,
                        name,
                        j,
                        group_seed,
                        float(time_limit),
                        str(log_dir),
                        per_planner[name],
                        robot_kw,
                        None if horizon is None else float(horizon),
                    )
                )
    return tasks


class _Collector:
    """The :class:`~cbf_ompl.app.bench_workers.Sink` of a bench: what ended how, and a progress bar."""

    def __init__(self, tasks: Sequence[RunTask], progress_bar: bool) -> None:
        self.order = {t: i for i, t in enumerate(tasks)}
        self.results: dict[int, RunResult] = {}
        self.crashes: list[Crash] = []
        self.bar = _Progress(len(tasks), progress_bar)

    def finished(self, task: RunTask, result: RunResult) -> None:
        self.results[self.order[task]] = result
        self.bar.tick()

    def crashed(self, crash: Crash) -> None:
        self.crashes.append(crash)
        self.bar.tick()


def run_benchmark(
    scenes: Sequence[str],
    robot: str,
    planners: Sequence[str],
    runs: int,
    time_limit: float,
    out_dir: Path,
    *,
    jobs: int = 1,
    dask_address: str | None = None,
    seed: int = 1,
    plots: bool = True,
    progress_bar: bool = True,
    max_iterations: int = 0,
    planner_params: Mapping[str, Mapping[str, Any]] | None = None,
    robot_params: Mapping[str, Any] | None = None,
    check_problems: bool = True,
    horizon: float | None = None,
) -> dict[str, Any]:
    """Run the benchmark and write ``out_dir/benchmark.db``, the logs, ``extras.json`` and figures.

    Parameters
    ----------
    scenes
        Built-in scene names or scene files.
    robot
        Robot name.
    planners
        Planner names (:func:`cbf_ompl.app.planners.planner_names`).
    runs
        Runs per planner and scene.
    time_limit
        Time per run [s].
    out_dir
        Output directory (created).
    jobs
        Worker processes; 1 runs everything in this process.
    dask_address
        If given, the runs are Dask tasks on this scheduler instead.
    seed
        Base OMPL seed; run ``j`` of a scene and kind is seeded from it and
        ``j`` alone, so every ``jobs`` setting runs the same seeds.
    plots
        Also draw the figures.
    progress_bar
        Show a progress bar over runs (tqdm, on stderr).
    max_iterations
        If positive, our planners also stop after that many iterations, which
        makes their runs reproducible bit for bit (a time limit is not).
    planner_params
        Registry planner name -> its parameters (OMPL names for stock
        planners); recorded in each planner's configuration
        (``plannerConfigs.settings``) as ``name = value``.
    robot_params
        Keyword parameters of the robot; recorded as ``robot.name = value``.
    check_problems
        False when the caller has already checked every scene's problem for
        the robot (:meth:`~cbf_ompl.geometry.scene.Scene.check_problem`);
        the runs never check it again (their setups are built unchecked).
    horizon
        The space-time setups' last time [s] on moving scenes (default:
        :func:`~cbf_ompl.ompl_edge.spacetime.default_horizon`); every scene
        must move, and its robot reach the goal within it.

    Returns
    -------
    dict
        ``outcome`` (one line), ``database`` (None without any finished
        run), ``logs``, ``runs`` (recorded per planner, crashed runs
        included), ``crashed`` (one line per run whose worker died in it),
        ``not_run``, ``retried`` (runs redone after a lost Dask worker),
        ``figures`` and ``wall_time``.

    Raises
    ------
    ParameterError
        For invalid arguments.
    Interrupted
        After SIGINT or SIGTERM, once the database of the finished runs is
        written; ``summary`` holds the dict above.
    WorkerError
        When a worker raised, once the database of the finished runs is written.
    """
    _check_arguments(planners, runs, jobs, time_limit)
    check_seed_range(seed, runs, group_count(scenes, planners))
    if check_problems:
        _check_problems(scenes, robot, robot_params, planners)
    if horizon is not None:
        _check_horizon(scenes, robot, robot_params, horizon)
    out_dir = Path(out_dir)
    created = [p for p in (out_dir, out_dir / "logs") if not p.exists()]
    log_dir = _fresh_log_dir(out_dir)
    per_planner = _planner_params(planners, planner_params, max_iterations)
    tasks = make_tasks(scenes, robot, planners, runs, time_limit, seed, log_dir, per_planner, robot_params, horizon)
    if not dask_address:
        jobs = worker_count(jobs, len(tasks))
    try:
        summary, signum, failure = _execute_and_finish(tasks, out_dir, jobs, dask_address, plots, progress_bar)
    except CbfOmplError:
        # Nothing ran (a dead Dask scheduler): leave no empty folders behind.
        for folder in reversed(created):
            with contextlib.suppress(OSError):
                folder.rmdir()  # only if empty
        raise
    return _conclude(summary, signum, failure)


def _execute_and_finish(
    tasks: Sequence[RunTask], out_dir: Path, jobs: int, dask_address: str | None, plots: bool, progress_bar: bool
) -> tuple[dict[str, Any], int | None, WorkerError | None]:
    """Run every task, then take the one shutdown path however the runs ended.

    Returns
    -------
    tuple
        The summary of :func:`_finish` with its ``wall_time``, the signal
        that ended the runs early (None if none did) and the worker error
        that did (None if none).
    """
    t0 = time.perf_counter()
    sink = _Collector(tasks, progress_bar)
    signum: int | None = None
    failure: WorkerError | None = None
    with sigterm_raises():
        try:
            execute(tasks, sink, jobs=jobs, dask_address=dask_address)
        except KeyboardInterrupt as e:  # Ctrl-C, or Interrupted from SIGTERM
            signum = getattr(e, "signum", signal.SIGINT)
        except WorkerError as e:
            failure = e
        finally:
            sink.bar.close()
        # The shutdown path, for every ending. A second SIGTERM must not cut
        # the database short; a second Ctrl-C still can (the logs stay).
        with sigterm_ignored():
            summary = _finish(out_dir, tasks, sink, plots=plots and signum is None and failure is None)
    summary["wall_time"] = time.perf_counter() - t0
    return summary, signum, failure


def _conclude(summary: dict[str, Any], signum: int | None, failure: WorkerError | None) -> dict[str, Any]:
    """Put how the bench ended in front of the summary's ``outcome``; raise unless it finished."""
    if signum is not None:
        what = "interrupted" if signum == signal.SIGINT else "stopped"
        summary["outcome"] = f"bench {what} by {signal_name(signum)}: " + summary["outcome"]
        log.info("%s", summary["outcome"])
        raise Interrupted(signum, summary["outcome"], summary)
    if failure is not None:
        summary["outcome"] = f"bench failed: {failure}: " + summary["outcome"]
        raise WorkerError(summary["outcome"]) from failure
    summary["outcome"] = "bench finished: " + summary["outcome"]
    log.info("%s", summary["outcome"])
    return summary


def _planner_params(
    planners: Sequence[str], planner_params: Mapping[str, Mapping[str, Any]] | None, max_iterations: int
) -> dict[str, dict[str, Any]]:
    """The parameters of every planner, with ``max_iterations`` for ours (an explicit value wins)."""
    from .planners import get_spec

    per_planner = {name: dict((planner_params or {}).get(name, {})) for name in planners}
    if max_iterations:
        for name in planners:
            if get_spec(name).ours:
                per_planner[name].setdefault("max_iterations", int(max_iterations))
    return per_planner


def _check_arguments(planners: Sequence[str], runs: int, jobs: int, time_limit: float) -> None:
    from .planners import get_spec

    specs = [get_spec(p) for p in planners]
    if len({s.name for s in specs}) != len(specs):
        raise ParameterError("planners", ",".join(planners), "lists a planner twice")
    for field_name, value in (("runs", runs), ("jobs", jobs)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ParameterError(field_name, value, "must be a positive integer")
    from .plan import check_time_limit

    check_time_limit(time_limit)


def _check_problems(
    scenes: Sequence[str], robot: str, robot_params: Mapping[str, Any] | None, planners: Sequence[str] = ()
) -> None:
    """Load every scene and check its problem for the robot and planners before the first run (each run would fail alike).

    Raises
    ------
    SceneError
        Naming the scene: a file that does not load, a start or goal that
        is not free, a start that breaks the robot's limits.
    ParameterError
        For an unknown robot or a robot parameter it refuses, a robot or a
        planner with no form of a scene's dimension.
    """
    from ..exceptions import SceneError
    from ..geometry.builtin_scenes import load_scene
    from ..robots import robot_for_scene
    from .planners import get_spec

    for name in scenes:
        scene = load_scene(name)
        model = robot_for_scene(robot, scene, **dict(robot_params or {}))
        for planner in planners:
            get_spec(planner).check_scene(scene, str(name))
        try:
            scene.check_problem(model.state_dim, model)
        except SceneError as e:
            if e.source is not None:
                raise
            raise SceneError(e.field, e.value, e.reason, source=str(name)) from None


def _check_horizon(scenes: Sequence[str], robot: str, robot_params: Mapping[str, Any] | None, horizon: float) -> None:
    """A horizon suits every scene: each one moves, and its robot can reach the goal within it.

    Raises
    ------
    ParameterError
        On ``horizon``, naming the scene: a static scene (the horizon would
        be silently ignored there) or a horizon the robot cannot reach the
        goal in (:func:`~cbf_ompl.ompl_edge.spacetime.check_horizon`).
    """
    from ..geometry.builtin_scenes import load_scene
    from ..ompl_edge.spacetime import check_horizon
    from ..robots import robot_for_scene

    for name in scenes:
        scene = load_scene(name)
        if not scene.is_moving:
            raise ParameterError("horizon", horizon, f"applies to moving scenes only (scene {name!r} stands still)")
        try:
            check_horizon(horizon, scene, robot_for_scene(robot, scene, **dict(robot_params or {})))
        except ParameterError as e:
            raise ParameterError("horizon", horizon, f"{e.reason} (scene {name!r})") from None


def _fresh_log_dir(out_dir: Path) -> Path:
    log_dir = out_dir / "logs"
    try:
        log_dir.mkdir(parents=True, exist_ok=True)
        for pattern in ("*.log", "*.log.tmp", "*.log.started"):
            for old in log_dir.glob(pattern):
                old.unlink()  # a previous benchmark's logs must not be merged into this one
        probe = log_dir / ".write-test"
        probe.write_text("", encoding="utf-8")
        probe.unlink()
    except OSError as e:
        raise ParameterError("out", str(out_dir), f"cannot write there: {e.strerror or e}") from e
    return log_dir


def _finish(out_dir: Path, tasks: Sequence[RunTask], sink: _Collector, *, plots: bool) -> dict[str, Any]:
    """Record the crashed runs, build the database from every log there is, summarise."""
    from .plan import package_versions

    versions = package_versions()
    for crash in sink.crashes:
        write_crash_log(crash, versions)
    # Dask's start markers, and the temporary file of a run killed while saving its log.
    for leftover in [*(out_dir / "logs").glob("*.log.started"), *(out_dir / "logs").glob("*.log.tmp")]:
        leftover.unlink(missing_ok=True)
    db = merge_existing_logs(out_dir)
    counts = run_counts(db) if db is not None else {}
    results = [sink.results[i] for i in sorted(sink.results)]
    figures: list[str] = []
    if db is not None:
        extras = _merge_extras(results)
        extras["first_solution"] = first_solution_times(db)
        (out_dir / "extras.json").write_text(json.dumps(extras), encoding="utf-8")
        if plots:
            from .plotting import plot_benchmark

            figures = [str(p) for p in plot_benchmark(db, out_dir)]
    # A run whose log was saved just before the end, but not yet reported, finished too.
    finished = sum(1 for i, t in enumerate(tasks) if i in sink.results or t.log_path.is_file())
    crashed = len(sink.crashes)
    not_run = len(tasks) - finished - crashed
    retried = sum(1 for r in results if r.retried)
    parts = [f"{finished} of {len(tasks)} runs finished"]
    if crashed:
        first = sink.crashes[0]
        parts.append(f"{crashed} crashed (first: {first.task.describe()}, worker {first.cause()})")
    if not_run:
        parts.append(f"{not_run} not run")
    if retried:
        parts.append(f"{retried} redone after a lost Dask worker")
    where = f"database {db}" if db is not None else "no run finished, no database"
    return {
        "outcome": ", ".join(parts) + "; " + where,
        "database": None if db is None else str(db),
        "logs": sorted(str(p) for p in (out_dir / "logs").glob("*.log")),
        "runs": {str(k): int(v) for k, v in sorted(counts.items())},
        "crashed": [f"{c.task.describe()}: worker {c.cause()}" for c in sink.crashes],
        "not_run": not_run,
        "retried": retried,
        "figures": figures,
    }


class _Progress:
    """A tqdm bar over runs when available and wanted; a thread-safe tick."""

    def __init__(self, total: int, enabled: bool) -> None:
        self._bar: Any = None
        self._lock = threading.Lock()
        if enabled:
            try:
                from tqdm import tqdm

                self._bar = tqdm(total=total, unit="run", desc="bench", leave=False)
            except ImportError:
                log.info("tqdm not installed: no progress bar")

    def tick(self, n: int = 1) -> None:
        with self._lock:
            if self._bar is not None:
                self._bar.update(n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _merge_extras(results: list[RunResult]) -> dict[str, Any]:
    best: dict[str, Any] = {}
    adaptations: list[dict[str, Any]] = []
    scene = None
    for r in results:
        scene = scene or r.scene
        if r.scene != scene:
            continue
        if r.best is not None and (r.name not in best or r.best["cost"] < best[r.name]["cost"]):
            best[r.name] = r.best
        if not adaptations and r.adaptations:
            # The first run that adapted stands for the sampler (Fig. 4).
            adaptations = r.adaptations
    # Path and adaptation figures show the first scene; all scenes are in
    # the database.
    return {"scene": scene, "best": best, "adaptations": adaptations}
