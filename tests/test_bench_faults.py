"""Every way a ``cbf-ompl bench`` can end, as a subprocess: one shutdown path.

Each test starts the command line in its own process group, waits until a
few runs have saved their logs, delivers the fault (SIGINT to the group or to
the main process only, SIGTERM, SIGKILL of one worker, a planner that kills
its own process, a lost Dask worker) and checks:

* the exit status (130 SIGINT, 143 SIGTERM, 3 for crashed runs, 0 otherwise);
* the database: built, one row per finished or crashed run, no more;
* no process of the bench's group is left;
* the last line on stderr names what happened and where the database is.

The fault-injection planner ``crash-test`` exists only with
``CBF_OMPL_TEST_PLANNERS=1`` (see ``cbf_ompl/app/_fault_injection.py``).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from cbf_ompl.app._fault_injection import group_members, worker_pids

# Bounded waits (polling), never wall-clock assertions.
_WAIT = 180.0


@pytest.fixture
def spawn() -> Iterator[list[subprocess.Popen[str]]]:
    """Processes started by a test; their whole groups are killed afterwards, whatever happened."""
    started: list[subprocess.Popen[str]] = []
    yield started
    for proc in started:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, signal.SIGKILL)
        with contextlib.suppress(Exception):
            proc.communicate(timeout=30)


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(spawn: list[subprocess.Popen[str]], argv: list[str], env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    full_env = {**os.environ, "CBF_OMPL_TEST_PLANNERS": "1", **(env or {})}
    proc = subprocess.Popen(
        [sys.executable, "-m", "cbf_ompl", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env=full_env,
        # A shell's background job starts with SIGINT ignored, and so would
        # the bench: give it the default disposition a terminal gives.
        preexec_fn=_default_sigint,
    )
    spawn.append(proc)
    return proc


def _bench_argv(out: Path, planners: str, runs: int, jobs: int, time_limit: str = "0.2") -> list[str]:
    return [
        "-q", "bench", "empty", "--robot", "single-integrator", "--planners", planners, "--runs", str(runs),
        "--time", time_limit, "--out", str(out), "--no-plots", "--jobs", str(jobs),
    ]  # fmt: skip


def _wait_for_logs(proc: subprocess.Popen[str], out: Path, n: int) -> None:
    deadline = time.monotonic() + _WAIT
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list((out / "logs").glob("*.log"))) >= n:
            return
        time.sleep(0.05)
    assert proc.poll() is None, f"the bench ended before {n} logs: {proc.communicate()}"


def _finish(proc: subprocess.Popen[str]) -> str:
    _, err = proc.communicate(timeout=_WAIT)
    # Every worker is reaped before the main process exits. multiprocessing's
    # resource tracker ends by itself once the main process is gone, and on a
    # loaded machine (CI beside a benchmark and a soak: 3 times the 2 cores)
    # a process of the group was seen still exiting at the first look, so
    # the group gets 10 s to empty; a leaked worker never does.
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and group_members(proc.pid):
        time.sleep(0.05)
    assert group_members(proc.pid) == [], "processes of the bench were left running"
    assert "Traceback" not in err, err
    return err.strip().splitlines()[-1]


def _runs(db: Path) -> list[tuple[str, int, int | None, int | None]]:
    con = sqlite3.connect(db)
    try:
        cols = {r[1] for r in con.execute("PRAGMA table_info(runs)")}
        sig = "r.crash_signal" if "crash_signal" in cols else "NULL"
        return con.execute(
            f"SELECT p.name, r.status, {sig}, r.run_seed FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid"
        ).fetchall()
    finally:
        con.close()


def _finished_count(line: str) -> tuple[int, int]:
    m = re.search(r"(\d+) of (\d+) runs finished", line)
    assert m, line
    return int(m.group(1)), int(m.group(2))


def test_normal_end(tmp_path: Path, spawn: list[subprocess.Popen[str]]) -> None:
    out = tmp_path / "b"
    proc = _start(spawn, _bench_argv(out, "rrt,cbf-rrt", 3, 2, "0.05"))
    line = _finish(proc)
    assert proc.returncode == 0
    assert line == f"cbf-ompl: bench finished: 6 of 6 runs finished; database {out / 'benchmark.db'}"
    rows = _runs(out / "benchmark.db")
    assert len(rows) == 6 and all(status != 7 for _, status, _, _ in rows)
    # Every run carries its own seed: runs 0, 1, 2 of the group seeded 1.
    assert sorted(seed for *_, seed in rows) == [1, 1, 2, 2, 3, 3]


@pytest.mark.parametrize(
    ("target", "signum", "jobs", "code", "what"),
    [
        ("group", signal.SIGINT, 2, 130, "interrupted by SIGINT"),  # Ctrl-C in a terminal
        ("main", signal.SIGINT, 2, 130, "interrupted by SIGINT"),  # kill -INT PID, timeout(1)
        ("main", signal.SIGTERM, 2, 143, "stopped by SIGTERM"),  # docker stop, systemd, Slurm
        ("group", signal.SIGINT, 1, 130, "interrupted by SIGINT"),  # the runs in the main process
        ("main", signal.SIGTERM, 1, 143, "stopped by SIGTERM"),
    ],
)
def test_signal_keeps_finished_runs(
    tmp_path: Path, spawn: list[subprocess.Popen[str]], target: str, signum: int, jobs: int, code: int, what: str
) -> None:
    out = tmp_path / "b"
    proc = _start(spawn, _bench_argv(out, "cbf-rrtstar", 40, jobs))
    _wait_for_logs(proc, out, 2)
    if target == "group":
        os.killpg(proc.pid, signum)
    else:
        os.kill(proc.pid, signum)
    line = _finish(proc)
    assert proc.returncode == code, line
    assert line.startswith(f"cbf-ompl: bench {what}: "), line
    assert line.endswith(f"; database {out / 'benchmark.db'}"), line
    finished, total = _finished_count(line)
    assert total == 40 and 2 <= finished < total  # stopped early, not after every remaining run
    assert f"{total - finished} not run" in line
    rows = _runs(out / "benchmark.db")
    # Exactly the finished runs: none lost, none half-written, none invented.
    assert len(rows) == finished == len(list((out / "logs").glob("*.log")))


def test_killed_worker_costs_one_run(tmp_path: Path, spawn: list[subprocess.Popen[str]]) -> None:
    """SIGKILL of one worker (the OOM killer): its run is a crashed run, a fresh worker does the rest."""
    out = tmp_path / "b"
    proc = _start(spawn, _bench_argv(out, "cbf-rrtstar", 8, 2, "3.0"))
    _wait_for_logs(proc, out, 2)
    # Well into the next 3 s runs: a worker killed between saving a log and
    # reporting it has finished its run (and the bench counts it so).
    time.sleep(1.0)
    workers = worker_pids(proc.pid)
    assert workers
    os.kill(workers[0], signal.SIGKILL)
    line = _finish(proc)
    assert proc.returncode == 3, line
    assert "7 of 8 runs finished, 1 crashed" in line and "worker killed by SIGKILL" in line, line
    rows = _runs(out / "benchmark.db")
    assert len(rows) == 8
    crashed = [r for r in rows if r[1] == 7]
    assert len(crashed) == 1 and crashed[0][0] == "geometric_CBFRRTstar" and crashed[0][2] == signal.SIGKILL
    assert crashed[0][3] is not None  # its seed


def test_workers_die_with_a_killed_main_process(tmp_path: Path, spawn: list[subprocess.Popen[str]]) -> None:
    """SIGKILL of the main process cannot be handled there; its workers still end (no orphan goes on planning)."""
    out = tmp_path / "b"
    proc = _start(spawn, _bench_argv(out, "cbf-rrtstar", 40, 2))
    _wait_for_logs(proc, out, 1)
    workers = worker_pids(proc.pid)
    assert len(workers) == 2
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=_WAIT)
    deadline = time.monotonic() + _WAIT  # a bound on the wait, not a timing claim
    while group_members(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert group_members(proc.pid) == []
    # The finished runs' logs stay, whole.
    assert list((out / "logs").glob("*.log"))


@pytest.mark.parametrize("jobs", [2])
def test_segfaulting_planner_costs_one_run(tmp_path: Path, spawn: list[subprocess.Popen[str]], jobs: int) -> None:
    """A planner that segfaults (the test planner kills itself on its 3rd run) costs only that run."""
    out = tmp_path / "b"
    env = {"CBF_OMPL_TEST_CRASH": f"SIGSEGV:3:{tmp_path / 'count'}"}
    proc = _start(spawn, _bench_argv(out, "rrt,crash-test", 5, jobs, "0.05"), env)
    line = _finish(proc)
    assert proc.returncode == 3, line
    assert "9 of 10 runs finished, 1 crashed (first: crash-test run " in line, line
    assert "worker killed by SIGSEGV" in line and line.endswith(f"; database {out / 'benchmark.db'}")
    rows = _runs(out / "benchmark.db")
    assert len(rows) == 10
    assert [(name, sig) for name, status, sig, _ in rows if status == 7] == [("geometric_CrashTest", signal.SIGSEGV)]
    assert sum(1 for name, status, _, _ in rows if name == "geometric_CrashTest" and status != 7) == 4


def test_crash_test_planner_is_hidden_from_users() -> None:
    env = {k: v for k, v in os.environ.items() if k != "CBF_OMPL_TEST_PLANNERS"}
    code = "from cbf_ompl.app.planners import planner_names; print(','.join(planner_names()))"
    names = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert names.returncode == 0 and "crash-test" not in names.stdout and "rrt" in names.stdout


@pytest.fixture
def dask_env(request: pytest.FixtureRequest, tmp_path: Path) -> dict[str, str]:
    """Extra environment of the Dask scheduler and worker (``indirect`` parameter; ``{tmp}`` is ``tmp_path``)."""
    return {k: v.replace("{tmp}", str(tmp_path)) for k, v in getattr(request, "param", {}).items()}


@pytest.fixture
def dask_cluster(tmp_path: Path, spawn: list[subprocess.Popen[str]], dask_env: dict[str, str]) -> Iterator[str]:
    """A real ``dask scheduler`` and one ``dask worker`` (with its nanny) on loopback."""
    pytest.importorskip("distributed", reason="dask[distributed] is not installed")
    env = {**os.environ, **dask_env}
    dask = str(Path(sys.executable).parent / "dask")
    sched_file = tmp_path / "scheduler.json"
    for argv in (
        [dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)],
        [dask, "worker", "--scheduler-file", str(sched_file), "--nthreads", "1", "--nworkers", "1",
         "--host", "127.0.0.1", "--no-dashboard"],
    ):  # fmt: skip
        proc = subprocess.Popen(
            argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True, env=env
        )
        spawn.append(proc)  # type: ignore[arg-type]
        deadline = time.monotonic() + _WAIT
        while not sched_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
    yield json.loads(sched_file.read_text())["address"]


def _dask_worker_pid(address: str) -> int:
    from distributed import Client

    with Client(address, timeout=60) as client:
        client.wait_for_workers(1, timeout=_WAIT)
        return int(next(iter(client.run(os.getpid).values())))


def test_lost_dask_worker_loses_at_most_its_run(tmp_path: Path, spawn: list[subprocess.Popen[str]], dask_cluster: str) -> None:
    out = tmp_path / "b"
    pid = _dask_worker_pid(dask_cluster)
    proc = _start(spawn, [*_bench_argv(out, "cbf-rrtstar", 8, 1), "--dask", dask_cluster])
    _wait_for_logs(proc, out, 2)
    os.kill(pid, signal.SIGKILL)  # the worker process; its nanny starts a fresh one
    line = _finish(proc)
    assert proc.returncode == 0, line
    # Dask reran the lost run on the fresh worker (and any run whose result had
    # not reached the scheduler yet): every run is there once.
    m = re.match(r"cbf-ompl: bench finished: 8 of 8 runs finished, (\d) redone after a lost Dask worker; database ", line)
    assert m and int(m.group(1)) >= 1, line
    rows = _runs(out / "benchmark.db")
    assert len(rows) == 8 and sorted(seed for *_, seed in rows) == list(range(1, 9))


@pytest.mark.parametrize(
    "dask_env",
    [
        {
            # No second attempt: the run that kills its worker is reported, not retried.
            "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0",
            "CBF_OMPL_TEST_PLANNERS": "1",
            "CBF_OMPL_TEST_CRASH": "SIGSEGV:2:{tmp}/count",
        }
    ],
    indirect=True,
)
def test_dask_run_that_kills_its_worker_is_a_crashed_run(
    tmp_path: Path, spawn: list[subprocess.Popen[str]], dask_env: dict[str, str], dask_cluster: str
) -> None:
    out = tmp_path / "b"
    proc = _start(spawn, [*_bench_argv(out, "crash-test", 4, 1, "0.05"), "--dask", dask_cluster])
    line = _finish(proc)
    assert proc.returncode == 3, line
    # Dask also fails the runs queued on the dying worker: those never started, so they are not run.
    m = re.search(r": (\d) of 4 runs finished, 1 crashed \(first: crash-test run \d \(seed \d\) on (\S+), ", line)
    assert m, line
    assert "worker lost on every attempt (Dask KilledWorker)" in line, line
    finished = int(m.group(1))
    if finished < 3:
        assert f"{3 - finished} not run" in line
    rows = _runs(out / "benchmark.db")
    assert len(rows) == finished + 1 and sum(1 for _, status, _, _ in rows if status == 7) == 1


@pytest.mark.parametrize(
    ("planner", "signum"), [("cbf-rrtstar", signal.SIGTERM), ("rrtstar", signal.SIGTERM), ("cbf-rrtstar", signal.SIGINT)]
)
def test_plan_signal_writes_partial_record(
    tmp_path: Path, spawn: list[subprocess.Popen[str]], planner: str, signum: int
) -> None:
    out = tmp_path / "run.json"
    argv = ["-v", "plan", "empty", "--robot", "single-integrator", "--planner", planner, "--time", "120"]
    proc = _start(spawn, [*argv, "--json", str(out)])
    assert proc.stderr is not None
    for raw in proc.stderr:  # INFO "planning with ..." comes right before solve
        if "planning with" in raw:
            break
    time.sleep(1.0)  # time to find a path in the empty scene
    os.kill(proc.pid, signum)
    _, err = proc.communicate(timeout=_WAIT)
    assert proc.returncode == 128 + signum, err
    name = signal.Signals(signum).name
    assert err.strip().splitlines()[-1] == f"cbf-ompl: plan stopped by {name}: best path so far; record written to {out}"
    rec = json.loads(out.read_text(encoding="utf-8"))
    assert rec["status"] == "interrupted"
    assert rec["time"] < 120.0 and rec["solved"] and len(rec["path"]) >= 2 and rec["unsafe_states"] == 0
