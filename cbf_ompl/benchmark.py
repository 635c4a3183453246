"""``ompl.tools.Benchmark`` pipeline: shards, in-place completion, one SQLite database.

For every scene, the requested planners are split by setup kind into a
*geometric* experiment (stock ``og`` planners and ours on an
``og.SimpleSetup``) and a *control* experiment (``oc.RRT`` with the plain or
CBF-QP propagator and our planner on an ``oc.SimpleSetup``); the two have
separate Benchmark objects and logs, because ``og.RRTstar`` inside a control
Benchmark crashes (OMPL notes §5). Both use the scene's validity checker and
the path-length objective.

Runs are split into *shards* (``--jobs``): each shard is its own Benchmark
in its own process (or Dask task) with its own seed and log file, and all
logs are read into one database with OMPL's own reader
(``ompl.tools.readBenchmarkLog``). Shards of one experiment share its name,
so Planner Arena shows them as one problem.

Our planners are pure Python, so Benchmark records only its built-in fields
for them. After ``benchmark()`` the recorded runs are completed in place
(OMPL notes §6) by a :class:`~cbf_ompl.bench_instrument.RunRecorder`: best
cost, graph states and motions, iterations, first solution time and
vertices, QP solves, minimum barrier, unsafe states (the independent check
of :func:`cbf_ompl.verify.verify_path`), a progress series (time, best
cost, iterations, vertices) and the planner's settings. Stock planners keep
OMPL's columns; every run also gets ``unsafe states`` from the same check
and the comparable path metrics of :mod:`cbf_ompl.metrics`. Seeds and
package versions go to the experiment's ``setup`` text and the planners'
settings, never to experiment parameters (Planner Arena 1.0.1 takes those
for problem parameters and its Progress page fails on them).

Beside the database, ``extras.json`` keeps what SQL cannot hold for the
figures: the scene, each planner's best path and tree, and the adaptive
sampler's adaptations.
"""

from __future__ import annotations

import contextlib
import gc
import io
import json
import logging
import math
import os
import sqlite3
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .bench_instrument import OUR_PROPERTIES
from .exceptions import CbfOmplError, ParameterError

__all__ = [
    "CHUNK_RUNS",
    "OUR_PROPERTIES",
    "ShardResult",
    "ShardSpec",
    "make_shards",
    "merge_existing_logs",
    "merge_logs",
    "run_benchmark",
    "run_information",
    "run_shard",
]

log = logging.getLogger(__name__)

#: Runs per Benchmark inside a shard: each chunk's log is saved as soon as its
#: runs finish, so an interrupted benchmark keeps every finished chunk.
CHUNK_RUNS = 5
# Nodes kept per tree in extras.json (best run per planner), to bound its size.
_MAX_TREE_EDGES = 4000


@dataclass(frozen=True)
class ShardSpec:
    """One Benchmark to run: a scene, a setup kind, planners and a number of runs."""

    scene: str
    robot: str
    kind: str
    planners: tuple[str, ...]
    runs: int
    time_limit: float
    seed: int
    index: int
    log_dir: str
    #: Index, among all runs of this scene and kind, of the shard's first run.
    first_run: int = 0
    #: Parameters for our planners, as ``(name, value)`` pairs (picklable for Dask).
    planner_params: tuple[tuple[str, Any], ...] = ()

    @property
    def experiment(self) -> str:
        """Experiment name, shared by all shards of a scene and kind."""
        return f"{Path(self.scene).stem}-{self.robot}-{self.kind}"

    @property
    def log_path(self) -> Path:
        """Log of the shard's first chunk (see :meth:`chunk_log_path`)."""
        return self.chunk_log_path(0)

    def chunk_log_path(self, chunk: int) -> Path:
        """Log of chunk ``chunk`` of this shard (chunk 0 has the plain shard name)."""
        part = "" if chunk == 0 else f"-part{chunk}"
        return Path(self.log_dir) / f"{self.experiment}-shard{self.index}{part}.log"


@dataclass
class ShardResult:
    """What a shard hands back (JSON-ready)."""

    log: str
    runs: int
    logs: list[str] = field(default_factory=list)
    best: dict[str, Any] = field(default_factory=dict)
    adaptations: list[dict[str, Any]] = field(default_factory=list)
    scene: dict[str, Any] | None = None


def make_shards(
    scenes: Sequence[str],
    robot: str,
    planners: Sequence[str],
    runs: int,
    time_limit: float,
    jobs: int,
    seed: int,
    log_dir: Path,
    planner_params: tuple[tuple[str, Any], ...] = (),
) -> list[ShardSpec]:
    """Split the benchmark into shards: per scene and kind, ``runs`` over up to ``jobs`` shards."""
    from .planners import get_spec

    kinds: dict[str, list[str]] = {"geometric": [], "control": []}
    for name in planners:
        kinds[get_spec(name).kind].append(name)
    shards: list[ShardSpec] = []
    for scene in scenes:
        for kind, names in kinds.items():
            if not names:
                continue
            n_shards = max(1, min(jobs, runs))
            base, extra = divmod(runs, n_shards)
            # Run j of a scene and kind is seeded with group_seed + j whatever
            # the sharding (see run_shard's pre-run event), so --jobs changes
            # which process runs it, not what it runs.
            group_seed = seed + 100003 * len({(sh.scene, sh.kind) for sh in shards})
            first = 0
            for k in range(n_shards):
                count = base + (1 if k < extra else 0)
                shards.append(
                    ShardSpec(
                        scene,
                        robot,
                        kind,
                        tuple(names),
                        count,
                        float(time_limit),
                        group_seed,
                        k,
                        str(log_dir),
                        first,
                        tuple(planner_params),
                    )
                )
                first += count
    return shards


def run_shard(spec: ShardSpec, tick: Callable[[], None] | None = None) -> ShardResult:
    """Run one shard's Benchmarks, complete our runs in place and save their logs.

    The shard's runs are split into chunks of at most :data:`CHUNK_RUNS`
    runs, each its own ``ompl.tools.Benchmark`` on the same setup, whose log
    is written (atomically, through a temporary file) as soon as its runs
    finish; an interrupted shard therefore keeps its finished chunks.

    Parameters
    ----------
    spec
        The shard.
    tick
        Called after every run (progress bars).
    """
    from ompl import tools as ot
    from ompl import util as ou

    from .bench_instrument import RunRecorder
    from .plan import package_versions, path_length
    from .planners import get_spec, make_setup
    from .propagator import CbfQpPropagator
    from .robots import make_robot
    from .scene import load_scene
    from .setups import seed_ompl, setup_parts

    ou.setLogLevel(ou.LOG_ERROR)
    scene = load_scene(spec.scene)
    robot = make_robot(spec.robot)
    seed_ompl(spec.seed)
    control = spec.kind == "control"
    setup = make_setup(spec.kind, scene, robot, cbf=True)
    si = setup.getSpaceInformation()
    parts = setup_parts(setup)
    cbf_prop = parts.propagator
    plain_prop = None
    if control:
        assert cbf_prop is not None
        # One control setup serves oc.RRT with and without the CBF filter:
        # the pre-run event swaps the propagator (si is shared by all runs).
        plain_prop = CbfQpPropagator(scene, robot, dt=cbf_prop.dt, cbf=False, state_space=parts.state_space)
    specs = {get_spec(n).label: get_spec(n) for n in spec.planners}

    def resolve(name: str) -> Any:
        # Some OMPL planners rename themselves in setup() (og.BITstar becomes
        # "kBITstar" with k-nearest neighbours), so a unique suffix match
        # stands in for an exact one.
        if name in specs:
            return specs[name]
        hits = [ps for label, ps in specs.items() if name.endswith(label)]
        return hits[0] if len(hits) == 1 else None
    best: dict[str, Any] = {}
    adaptations: list[dict[str, Any]] = []
    current: dict[str, Any] = {}

    run_index: dict[str, int] = {}

    def before_run(planner: Any) -> None:
        # Seed every run from its index among all runs of the scene and
        # kind: the same run gets the same seed for every planner (paired
        # comparison) and for every --jobs setting. Our planners draw all
        # their randomness from OMPL's RNG at the start of solve, so this
        # reproduces their runs; stock OMPL planners keep a generator made
        # when the Benchmark allocated them, which this does not reset.
        name = planner.getName()
        idx = run_index.get(name, spec.first_run)
        run_index[name] = idx + 1
        seed_ompl(spec.seed + idx)
        ps = resolve(name)
        current["prop"] = None
        if control and ps is not None and not ps.ours:
            prop = cbf_prop if ps.cbf_propagator else plain_prop
            setup.setStatePropagator(prop)
            current["prop"] = prop

    def after_run(planner: Any, states: np.ndarray | None) -> None:
        name = planner.getName()
        ps = resolve(name)
        if ps is None:
            log.warning("run of unknown planner %r not completed", name)
        elif states is not None and len(states):
            cost = path_length(states)
            prev = best.get(name)
            if prev is None or cost < prev["cost"]:
                best[name] = {"cost": cost, "path": states[:, :2].tolist(), "tree": _tree(planner, ps, robot, si)}
        if ps is not None and ps.ours and not adaptations:
            _record_adaptations(planner, adaptations)
        if tick is not None:
            tick()

    recorder = RunRecorder(
        scene, robot, propagator=lambda planner: current.get("prop"), before_run=before_run, after_run=after_run
    )
    versions = package_versions()
    settings = {"seed INTEGER": str(int(spec.seed))}
    settings.update({f"{name} version VARCHAR(32)": v or "none" for name, v in versions.items()})
    logs: list[str] = []
    remaining = spec.runs
    chunk = 0
    while remaining > 0:
        count = min(CHUNK_RUNS, remaining)
        recorder.clear()
        bench = ot.Benchmark(setup, spec.experiment)
        for ps in specs.values():
            bench.addPlannerAllocator(
                lambda si_, ps=ps: ps.make_planner(si_, scene, robot, dict(spec.planner_params))
            )
        # No experiment parameters: Planner Arena 1.0.1 takes every one for a
        # problem parameter, and its Progress page cannot filter on them.
        bench.setPreRunEvent(recorder.pre)
        bench.setPostRunEvent(recorder.post)
        req = ot.Request(
            maxTime=spec.time_limit,
            maxMem=8192.0,
            runCount=count,
            # Stock planners' progress samples, as dense as ours (see planner._PROGRESS_PERIOD).
            timeBetweenUpdates=0.01,
            displayProgress=False,
            saveConsoleOutput=False,
            simplify=False,
        )
        bench.benchmark(req)
        exp = bench.getRecordedExperimentData()
        recorder.apply(exp, settings)
        for pl in exp.planners:
            ps = resolve(pl.name.split("_", 1)[1])
            if ps is not None:
                pl.common["registry name VARCHAR(64)"] = ps.name
        exp.setupInfo = exp.setupInfo + run_information(spec.seed, chunk, versions)
        path = spec.chunk_log_path(chunk)
        path.parent.mkdir(parents=True, exist_ok=True)
        # Written under a temporary name and renamed, so that a run killed
        # while saving never leaves a truncated *.log to be merged.
        tmp = path.with_name(path.name + ".tmp")
        bench.saveResultsToFile(str(tmp))
        os.replace(tmp, path)
        logs.append(str(path))
        # Benchmark's events close over the setup: drop every reference here
        # so the cycle is collected now rather than reported as a nanobind
        # leak at interpreter exit.
        bench.setPreRunEvent(_noop_pre)
        bench.setPostRunEvent(_noop_post)
        del bench, exp
        remaining -= count
        chunk += 1
    del recorder, before_run, after_run, setup, si, parts, cbf_prop, plain_prop, current
    gc.collect()
    return ShardResult(
        log=logs[0], runs=spec.runs, logs=logs, best=best, adaptations=adaptations, scene=scene.to_dict()
    )


def _noop_pre(planner: Any) -> None:
    del planner


def _noop_post(planner: Any, run: Any) -> None:
    del planner, run


def run_information(seed: int, chunk: int, versions: dict[str, str | None]) -> str:
    """Text appended to the experiment's ``setup``: the shard seed, the chunk and the package versions.

    Kept out of the experiment parameters, which Planner Arena 1.0.1 takes
    for problem parameters (its Progress page then fails on them).
    """
    lines = ["", "cbf-ompl run information:", f"  shard seed = {int(seed)}", f"  chunk = {int(chunk)}"]
    lines += [f"  {name} version = {v or 'none'}" for name, v in versions.items()]
    return "\n".join(lines) + "\n"


def _record_adaptations(planner: Any, adaptations: list[dict[str, Any]]) -> None:
    """The adaptive sampler's adaptations of a run, for the Fig. 4 figure (first run that adapted)."""
    vss = getattr(planner, "sampler", None)
    history = getattr(vss, "history", None) if vss is not None else None
    for a in history or ():
        adaptations.append(
            {
                "points": np.asarray(a.points)[:, :2].tolist(),
                "weights": np.asarray(a.weights).tolist(),
                "bandwidth": np.asarray(a.bandwidth)[:2].tolist(),
                "kl": a.kl,
                "num_goal_trajectories": int(a.num_goal_trajectories),
            }
        )


def _tree(planner: Any, ps: Any, robot: Any, si: Any) -> list[list[list[float]]]:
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
    pd = ob.PlannerData(si)
    planner.getPlannerData(pd)
    n = min(pd.numVertices(), _MAX_TREE_EDGES)
    xy = [robot.xy_from_ompl(pd.getVertex(i).getState()) for i in range(pd.numVertices())]
    for i in range(n):
        for j in pd.getEdges(i):
            edges.append([list(xy[i]), list(xy[int(j)])])
    return edges


def merge_existing_logs(out_dir: Path) -> Path | None:
    """Build ``out_dir/benchmark.db`` from whatever logs ``out_dir/logs`` holds.

    For a benchmark that was interrupted (or whose workers died): every
    chunk whose runs finished has its log there.

    Returns
    -------
    Path or None
        The database, or None when there is no log yet.
    """
    logs = sorted(str(p) for p in (Path(out_dir) / "logs").glob("*.log"))
    if not logs:
        return None
    db = Path(out_dir) / "benchmark.db"
    merge_logs(db, logs)
    return db


def merge_logs(db: Path, logs: Sequence[str | Path]) -> None:
    """Read all logs into one fresh database with OMPL's reader and compute its views."""
    from ompl import tools as ot

    db = Path(db)
    if db.exists():
        db.unlink()
    # OMPL's reader prints a line per log and planner; that goes to the log.
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        ot.readBenchmarkLog(str(db), [str(p) for p in logs], False)
        ot.computeViews(str(db), False)
    for line in buf.getvalue().splitlines():
        log.debug("readBenchmarkLog: %s", line)


def _add_first_solution_times(db: Path) -> dict[str, float]:
    """First-solution times of stock runs from their progress series (for plots)."""
    out: dict[str, float] = {}
    con = sqlite3.connect(db)
    try:
        cols = {r[1] for r in con.execute("PRAGMA table_info(progress)")}
        if "best_cost" not in cols:
            return out
        for runid, t in con.execute(
            "SELECT runid, MIN(time) FROM progress WHERE best_cost IS NOT NULL AND best_cost != 'inf' "
            "AND CAST(best_cost AS REAL) < 1e300 GROUP BY runid"
        ):
            out[str(runid)] = float(t)
    finally:
        con.close()
    return out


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


def _worker(spec: ShardSpec, queue: Any) -> dict[str, Any]:
    """Process-pool entry point: run a shard, ticking through ``queue``."""
    from ._logging import configure_logging

    configure_logging(-1)
    result = run_shard(spec, tick=(lambda: queue.put(1)) if queue is not None else None)
    return asdict(result)


def _dask_worker(spec: ShardSpec) -> dict[str, Any]:
    return asdict(run_shard(spec))


def _run_local(shards: list[ShardSpec], jobs: int, bar: _Progress) -> list[dict[str, Any]]:
    if jobs <= 1:
        return [asdict(run_shard(s, tick=bar.tick)) for s in shards]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    # spawn: a fresh interpreter per worker, no forked OMPL or nanobind state.
    ctx = mp.get_context("spawn")
    with ctx.Manager() as manager:
        queue = manager.Queue()
        stop = threading.Event()

        def drain() -> None:
            while not stop.is_set():
                try:
                    queue.get(timeout=0.1)
                except Exception:  # noqa: BLE001 - queue.Empty, or the manager shutting down
                    continue
                bar.tick()

        t = threading.Thread(target=drain, daemon=True)
        t.start()
        try:
            with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
                results = list(pool.map(_worker, shards, [queue] * len(shards)))
        finally:
            stop.set()
            t.join()
    return results


def _run_dask(shards: list[ShardSpec], address: str, bar: _Progress) -> list[dict[str, Any]]:
    try:
        from distributed import Client, as_completed
    except ImportError as e:
        raise ParameterError(
            "dask", address, "Dask is not installed: pip install cbf-ompl[distributed]"
        ) from e
    try:
        client = Client(address, timeout=10)
    except Exception as e:  # noqa: BLE001 - any connection problem is a user-facing error
        raise CbfOmplError(f"cannot connect to the Dask scheduler at {address}: {e}") from e
    try:
        futures = client.map(_dask_worker, shards, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        results: list[dict[str, Any] | None] = [None] * len(shards)
        for fut in as_completed(futures):
            results[index[fut.key]] = fut.result()
            bar.tick(shards[index[fut.key]].runs * len(shards[index[fut.key]].planners))
    finally:
        client.close()
    return [r for r in results if r is not None]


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
) -> dict[str, Any]:
    """Run the benchmark and write ``out_dir/benchmark.db``, the logs, ``extras.json`` and figures.

    Parameters
    ----------
    scenes
        Built-in scene names or scene files.
    robot
        Robot name.
    planners
        Planner names (:func:`cbf_ompl.planners.planner_names`).
    runs
        Runs per planner and scene.
    time_limit
        Time per run [s].
    out_dir
        Output directory (created).
    jobs
        Shards per experiment, run in that many worker processes.
    dask_address
        If given, the shards run on this Dask scheduler instead.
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

    Returns
    -------
    dict
        ``database``, ``logs``, ``runs`` (recorded per planner), ``figures``
        and ``wall_time``.

    Raises
    ------
    ParameterError
        For invalid arguments.
    """
    from .planners import get_spec

    specs = [get_spec(p) for p in planners]
    if len({s.name for s in specs}) != len(specs):
        raise ParameterError("planners", ",".join(planners), "lists a planner twice")
    for field_name, value in (("runs", runs), ("jobs", jobs)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ParameterError(field_name, value, "must be a positive integer")
    if not (isinstance(time_limit, (int, float)) and math.isfinite(time_limit) and time_limit > 0):
        raise ParameterError("time", time_limit, "must be a positive number of seconds")
    out_dir = Path(out_dir)
    log_dir = out_dir / "logs"
    try:
        log_dir.mkdir(parents=True, exist_ok=True)
        for old in [*log_dir.glob("*.log"), *log_dir.glob("*.log.tmp")]:
            old.unlink()  # a previous benchmark's logs must not be merged into this one
        probe = log_dir / ".write-test"
        probe.write_text("", encoding="utf-8")
        probe.unlink()
    except OSError as e:
        raise ParameterError("out", str(out_dir), f"cannot write there: {e.strerror or e}") from e
    params: tuple[tuple[str, Any], ...] = (("max_iterations", int(max_iterations)),) if max_iterations else ()
    shards = make_shards(scenes, robot, planners, runs, time_limit, jobs, seed, log_dir, params)
    total = sum(s.runs * len(s.planners) for s in shards)
    bar = _Progress(total, progress_bar)
    t0 = time.perf_counter()
    try:
        if dask_address:
            results = _run_dask(shards, dask_address, bar)
        else:
            results = _run_local(shards, jobs, bar)
    except KeyboardInterrupt:
        bar.close()
        # Keep what finished: every completed chunk has its log.
        partial = merge_existing_logs(out_dir)
        if partial is not None:
            log.warning("interrupted: database %s built from the finished runs' logs", partial)
        raise
    finally:
        bar.close()
    db = out_dir / "benchmark.db"
    logs = [p for r in results for p in (r.get("logs") or [r["log"]])]
    merge_logs(db, logs)
    extras = _merge_extras(results)
    extras["first_solution"] = _add_first_solution_times(db)
    (out_dir / "extras.json").write_text(json.dumps(extras), encoding="utf-8")
    con = sqlite3.connect(db)
    try:
        counts = dict(
            con.execute(
                "SELECT p.name, COUNT(*) FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid GROUP BY p.name"
            ).fetchall()
        )
    finally:
        con.close()
    figures: list[str] = []
    if plots:
        from .plotting import plot_benchmark

        figures = [str(p) for p in plot_benchmark(db, out_dir)]
    log.info("benchmark database %s (%d runs)", db, sum(counts.values()))
    return {
        "database": str(db),
        "logs": logs,
        "runs": {str(k): int(v) for k, v in sorted(counts.items())},
        "figures": figures,
        "wall_time": time.perf_counter() - t0,
    }


def _merge_extras(results: list[dict[str, Any]]) -> dict[str, Any]:
    best: dict[str, Any] = {}
    adaptations: list[dict[str, Any]] = []
    scene = None
    for r in results:
        scene = scene or r.get("scene")
        if r.get("scene") != scene:
            continue
        for name, b in r["best"].items():
            if name not in best or b["cost"] < best[name]["cost"]:
                best[name] = b
        if not adaptations and r["adaptations"]:
            adaptations = r["adaptations"]
    # Path and adaptation figures show the first scene; all scenes are in
    # the database.
    return {"scene": scene, "best": best, "adaptations": adaptations}
