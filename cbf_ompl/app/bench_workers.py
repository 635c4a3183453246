"""Who runs a bench's runs: this process, supervised worker processes, or a Dask cluster.

:func:`execute` hands every :class:`~cbf_ompl.app.bench_runs.RunTask` to one of
three executors and reports each finished run and each crashed run to a
:class:`Sink` as it happens, so whatever ends the bench, the caller knows
exactly which runs finished.

Worker processes (``--jobs J``, J > 1) are supervised one run at a time:

* each worker gets one task through its own pipe and answers with the result;
  the supervisor waits on all pipes at once, so it sees a dead worker (end of
  file on its pipe) at once;
* a worker that dies in a run (a segfault, the OOM killer's SIGKILL, any exit)
  costs that run only: the run is reported as a :class:`Crash` with the
  signal or exit code, and a fresh worker takes the remaining runs;
* workers ignore SIGINT (a terminal's Ctrl-C reaches the whole process
  group): the supervisor alone decides, and on any exception (KeyboardInterrupt,
  :class:`~cbf_ompl.exceptions.Interrupted` from SIGTERM, an error) it stops
  and reaps every worker before the exception goes on;
* a worker whose supervisor vanished (SIGKILL) exits by itself: the kernel
  sends it SIGKILL (``PR_SET_PDEATHSIG`` on Linux) and a watchdog thread checks
  its parent.

On Dask every run is its own task. Dask reschedules a task whose worker was
lost; the retry is noticed through a marker file the first attempt left, and
a run whose workers were all lost (``KilledWorker``) is reported as a crash.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Protocol

from ..exceptions import CbfOmplError, Interrupted, ParameterError
from .bench_runs import RunResult, RunTask, release_contexts, run_one

__all__ = [
    "Crash",
    "Sink",
    "WorkerError",
    "execute",
    "signal_name",
    "sigterm_ignored",
    "sigterm_raises",
]

log = logging.getLogger(__name__)

# Seconds a stopped worker gets to exit on SIGTERM before it is killed.
_STOP_GRACE = 3.0
# Period [s] of the orphan watchdog in a worker.
_WATCHDOG_PERIOD = 0.5
_PR_SET_PDEATHSIG = 1


class WorkerError(CbfOmplError):
    """A worker raised (a bug or a broken environment, not a dead process)."""


@dataclass(frozen=True)
class Crash:
    """A run whose worker died in it."""

    task: RunTask
    #: Seconds from handing the run out to seeing the worker gone (NaN if unknown).
    elapsed: float
    #: The signal that killed the worker, if one did.
    signal: int | None = None
    #: The worker's exit code, if it exited.
    exit_code: int | None = None
    #: What happened, in words (for a worker that was neither killed nor exited: Dask).
    reason: str = ""

    def cause(self) -> str:
        """``killed by SIGSEGV``, ``exited with code 3`` or the reason."""
        if self.signal is not None:
            return f"killed by {signal_name(self.signal)}"
        if self.exit_code is not None:
            return f"exited with code {self.exit_code}"
        return self.reason or "lost"


class Sink(Protocol):
    """Where :func:`execute` reports runs as they end."""

    def finished(self, task: RunTask, result: RunResult) -> None:
        """A run finished and its log is saved."""

    def crashed(self, crash: Crash) -> None:
        """A run's worker died in it."""


def signal_name(signum: int) -> str:
    """``SIGTERM`` for 15, ``signal 64`` for a number without a name."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


@contextlib.contextmanager
def sigterm_raises() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`~cbf_ompl.exceptions.Interrupted` in the main thread.

    So SIGTERM takes the same shutdown path as Ctrl-C (KeyboardInterrupt).
    Outside the main thread (where Python cannot handle signals) it does
    nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        del frame
        raise Interrupted(signum)

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


@contextlib.contextmanager
def sigterm_ignored() -> Iterator[None]:
    """Within the block SIGTERM is ignored (the main thread only): for work that must not be cut short."""
    if not _in_main_thread():
        yield
        return
    old = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def execute(tasks: Sequence[RunTask], sink: Sink, *, jobs: int = 1, dask_address: str | None = None) -> None:
    """Run ``tasks``, reporting each finished or crashed run to ``sink``.

    Parameters
    ----------
    tasks
        The runs, in the order they should start.
    sink
        Told about every run as it ends.
    jobs
        Worker processes; 1 runs everything in this process.
    dask_address
        If given, the runs are Dask tasks on this scheduler instead.

    Raises
    ------
    KeyboardInterrupt, Interrupted
        When a signal stopped the runs; every worker is reaped first.
    WorkerError
        When a worker raised; every worker is reaped first.
    """
    if dask_address:
        _run_dask(tasks, sink, dask_address)
    elif jobs <= 1:
        try:
            for task in tasks:
                try:
                    result = run_one(task)
                except Exception as e:  # noqa: BLE001 - the bench still saves what finished
                    raise WorkerError(f"{task.describe()}: {type(e).__name__}: {e}") from e
                sink.finished(task, result)
        finally:
            release_contexts()
    else:
        _Supervisor(tasks, sink, jobs).run()


# --------------------------------------------------------------------------- worker processes


def _worker_main(conn: Any, parent: int) -> None:
    """Entry point of a worker process: run the tasks sent through ``conn`` until None."""
    from .._logging import configure_logging

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent)
    configure_logging(-1)
    while True:
        task = conn.recv()
        if task is None:
            release_contexts()
            return
        try:
            result = run_one(task)
        except Exception as e:  # noqa: BLE001 - reported to the supervisor, which stops the bench
            log.debug("worker failed", exc_info=True)
            conn.send(("error", f"{task.describe()}: {type(e).__name__}: {e}"))
            return
        conn.send(("done", asdict(result)))


def _die_with_parent(parent: int) -> None:
    """Make sure this worker does not outlive its supervisor."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the watchdog alone
        pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)

    def watchdog() -> None:
        while os.getppid() == parent:
            time.sleep(_WATCHDOG_PERIOD)
        os._exit(1)

    threading.Thread(target=watchdog, name="cbf-ompl-orphan-watchdog", daemon=True).start()


class _Worker:
    """One supervised worker process and the run it is in."""

    def __init__(self, ctx: Any) -> None:
        self.conn, child = ctx.Pipe(duplex=True)
        self.process = ctx.Process(target=_worker_main, args=(child, os.getpid()), daemon=True)
        # Started with SIGINT ignored: a spawned interpreter keeps an ignored
        # SIGINT from its very first instruction, so a Ctrl-C during its
        # start-up cannot print a traceback from it.
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if _in_main_thread() else None
        try:
            self.process.start()
        finally:
            if old is not None:
                signal.signal(signal.SIGINT, old)
        child.close()
        self.task: RunTask | None = None
        self.since = 0.0

    def give(self, task: RunTask | None) -> None:
        self.task = task
        self.since = time.monotonic()
        try:
            self.conn.send(task)
        except OSError:  # already dead: its end of file on the pipe reports it
            pass

    def reap(self) -> int | None:
        self.process.join(timeout=_STOP_GRACE)
        if self.process.exitcode is None:
            self.process.kill()
            self.process.join()
        self.conn.close()
        return self.process.exitcode


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


class _Supervisor:
    """Hands runs to worker processes one at a time and replaces the ones that die."""

    def __init__(self, tasks: Sequence[RunTask], sink: Sink, jobs: int) -> None:
        import multiprocessing as mp

        # spawn: a fresh interpreter per worker, no forked OMPL or nanobind state.
        self.ctx = mp.get_context("spawn")
        self.pending = deque(tasks)
        self.sink = sink
        self.jobs = jobs
        self.workers: list[_Worker] = []
        # Every replacement follows a death in a run (which uses up that run)
        # or at start-up; the cap ends a bench whose workers cannot start.
        self.restarts = len(self.pending) + jobs

    def run(self) -> None:
        from multiprocessing.connection import wait

        try:
            for _ in range(min(self.jobs, len(self.pending))):
                self._start()
            while self.workers:
                ready = wait([w.conn for w in self.workers], timeout=1.0)
                for w in [w for w in self.workers if w.conn in ready]:
                    self._serve(w)
        finally:
            self._stop_all()
        for task in self.pending:
            log.warning("not run: %s (no worker left)", task.describe())

    def _start(self) -> None:
        w = _Worker(self.ctx)
        self.workers.append(w)
        w.give(self.pending.popleft())

    def _serve(self, w: _Worker) -> None:
        try:
            kind, payload = w.conn.recv()
        except (EOFError, OSError):
            self._bury(w)
            return
        if kind == "error":
            raise WorkerError(f"a worker failed: {payload}")
        assert w.task is not None
        self.sink.finished(w.task, RunResult(**payload))
        w.give(self.pending.popleft() if self.pending else None)

    def _bury(self, w: _Worker) -> None:
        """A worker's pipe closed: reap it, report its run, replace it."""
        task, elapsed = w.task, time.monotonic() - w.since
        self.workers.remove(w)
        code = w.reap()
        if task is not None and task.log_path.is_file():
            # Died after saving the run's log, before reporting it: the run
            # finished (its figures' extras are lost, its record is not).
            self.sink.finished(task, RunResult(log=str(task.log_path), name=task.label.split("_", 1)[1]))
        elif task is not None:
            sig = -code if code is not None and code < 0 else None
            if sig in (signal.SIGTERM, signal.SIGINT):
                # Stopped from outside (a service manager signalling the
                # whole group), not a crash: the run goes back in the queue.
                log.warning("worker stopped by %s in %s; the run will be redone", signal_name(sig), task.describe())
                self.pending.appendleft(task)
            else:
                crash = Crash(task, elapsed, signal=sig, exit_code=None if sig is not None else code)
                log.info("worker %s in %s; a fresh worker goes on", crash.cause(), task.describe())
                self.sink.crashed(crash)
        if self.pending and self.restarts > 0:
            self.restarts -= 1
            self._start()

    def _stop_all(self) -> None:
        """Stop every worker still running (SIGTERM, then SIGKILL after a grace period) and reap it.

        SIGINT and SIGTERM wait until every worker is reaped (a second
        signal must not leave a worker behind); then they are delivered.
        """
        with _signals_held():
            self._stop_workers()

    def _stop_workers(self) -> None:
        for w in self.workers:
            if w.process.is_alive():
                w.process.terminate()
        deadline = time.monotonic() + _STOP_GRACE
        for w in self.workers:
            w.process.join(timeout=max(0.0, deadline - time.monotonic()))
            if w.process.is_alive():
                w.process.kill()
                w.process.join()
            w.conn.close()
        self.workers.clear()


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    held = {signal.SIGINT, signal.SIGTERM}
    if not _in_main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


# --------------------------------------------------------------------------- Dask


def _started_marker(task: RunTask) -> Any:
    """The file a Dask attempt at ``task`` leaves when it starts (the bench removes them at its end)."""
    return task.log_path.with_name(task.log_path.name + ".started")


def _dask_task(task: RunTask) -> dict[str, Any]:
    """Dask entry point: run one task; note whether an earlier attempt was lost."""
    marker = _started_marker(task)
    retried = marker.exists()
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text("", encoding="utf-8")
    result = run_one(task)
    result.retried = retried
    return asdict(result)


def _run_dask(tasks: Sequence[RunTask], sink: Sink, address: str) -> None:
    try:
        from distributed import Client, KilledWorker, as_completed
    except ImportError as e:
        raise ParameterError("dask", address, "Dask is not installed: pip install cbf-ompl[distributed]") from e
    try:
        client = Client(address, timeout=10)
    except Exception as e:  # noqa: BLE001 - any connection problem is a user-facing error
        raise CbfOmplError(f"cannot connect to the Dask scheduler at {address}: {e}") from e
    live: dict[str, Any] = {}
    try:
        t0 = time.monotonic()
        futures = client.map(_dask_task, list(tasks), pure=False)
        by_key = {f.key: task for f, task in zip(futures, tasks)}
        live = {f.key: f for f in futures}
        for fut in as_completed(futures):
            task = by_key[fut.key]
            try:
                payload = fut.result()
            except KilledWorker:
                # Dask fails every task its dying worker held; only one that
                # had started (left its marker) died in a run.
                if _started_marker(task).exists():
                    sink.crashed(Crash(task, math.nan, reason="lost on every attempt (Dask KilledWorker)"))
                else:
                    log.warning("not run: %s (its Dask worker died before it started)", task.describe())
            except Exception as e:  # noqa: BLE001 - the task raised: a bug, reported as one line
                raise WorkerError(f"a Dask task failed: {task.describe()}: {type(e).__name__}: {e}") from e
            else:
                sink.finished(task, RunResult(**payload))
            # Released at once, so a worker lost later does not make the
            # scheduler recompute (rerun) a run that is already saved.
            live.pop(fut.key, None)
            fut.release()
        log.debug("Dask runs took %.1f s", time.monotonic() - t0)
    finally:
        if live:
            client.cancel(list(live.values()))
        client.close()
