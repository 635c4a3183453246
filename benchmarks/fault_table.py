"""Measure how ``cbf-ompl bench`` ends under each fault: the README's fault table.

Each row starts ``cbf-ompl bench paper --robot unicycle --planners
rrtstar,cbf-rrtstar --runs R --time T --jobs 2`` in its own process group,
delivers the fault once ``--after-logs`` runs have saved their logs (on a
busy machine a fixed number of seconds may fall before the first run), and
reports the exit status, the
seconds from the fault to the exit, the runs in the database, the processes
of the bench's group left afterwards and the last line on stderr::

    python benchmarks/fault_table.py --runs 30 --time 1 --after-logs 20

Rows: Ctrl-C (SIGINT to the group), SIGINT to the main process only,
SIGTERM to the main process, SIGKILL of one worker, a planner that
segfaults (the test-only ``crash-test`` planner in place of ``cbf-rrtstar``),
and, with ``--dask``, the SIGKILL of the only worker of a real ``dask
scheduler`` + ``dask worker`` on loopback.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cbf_ompl.app._fault_injection import group_members, worker_pids


def _db_runs(db: Path) -> int | None:
    if not db.is_file():
        return None
    con = sqlite3.connect(db)
    try:
        return int(con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
    finally:
        con.close()


def _row(name: str, fault: str, args: argparse.Namespace, work: Path, dask: str | None = None) -> dict[str, object]:
    out = work / name
    planners = "rrtstar,crash-test" if fault == "segfault" else "rrtstar,cbf-rrtstar"
    argv = [sys.executable, "-m", "cbf_ompl", "-q", "bench", "paper", "--robot", "unicycle", "--planners", planners]
    argv += ["--runs", str(args.runs), "--time", str(args.time), "--out", str(out), "--no-plots", "--jobs", "2"]
    if dask:
        argv += ["--dask", dask]
    env = dict(os.environ)
    if fault == "segfault":
        # The test planner kills its process on its solve number runs/2.
        env.update(CBF_OMPL_TEST_PLANNERS="1", CBF_OMPL_TEST_CRASH=f"SIGSEGV:{args.runs // 2}:{work / 'count'}")
    proc = subprocess.Popen(argv, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, start_new_session=True, env=env)
    try:
        t_start = time.monotonic()
        while len(list((out / "logs").glob("*.log"))) < args.after_logs and proc.poll() is None:
            time.sleep(0.05)
        # Into the next runs (a worker killed between saving and reporting a log has finished its run).
        time.sleep(0.3)
        t_fault = time.monotonic()
        if fault == "ctrl-c":
            os.killpg(proc.pid, signal.SIGINT)
        elif fault == "sigint-main":
            os.kill(proc.pid, signal.SIGINT)
        elif fault == "sigterm-main":
            os.kill(proc.pid, signal.SIGTERM)
        elif fault == "kill-worker":
            os.kill(worker_pids(proc.pid)[0], signal.SIGKILL)
        elif fault == "dask-worker":
            os.kill(args.dask_worker_pid, signal.SIGKILL)
        _, err = proc.communicate(timeout=3600)
        elapsed = time.monotonic() - t_fault
        left = group_members(proc.pid)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    lines = err.strip().splitlines()
    return {
        "row": name,
        "exit": proc.returncode,
        "fault_at_s": round(t_fault - t_start, 1),
        "exit_after_fault_s": round(elapsed, 1),
        "db_runs": _db_runs(out / "benchmark.db"),
        "of": 2 * args.runs,
        "left_processes": len(left),
        "line": lines[-1] if lines else "",
    }


@contextlib.contextmanager
def _dask_cluster(work: Path):  # type: ignore[no-untyped-def]
    from distributed import Client

    dask = str(Path(sys.executable).parent / "dask")
    sched = work / "scheduler.json"
    procs = [
        subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                          "--scheduler-file", str(sched)], stderr=subprocess.DEVNULL, start_new_session=True)
    ]  # fmt: skip
    try:
        while not sched.is_file():
            time.sleep(0.1)
        procs.append(
            subprocess.Popen([dask, "worker", "--scheduler-file", str(sched), "--nthreads", "2", "--nworkers", "1",
                              "--host", "127.0.0.1", "--no-dashboard"], stderr=subprocess.DEVNULL, start_new_session=True)
        )  # fmt: skip
        address = json.loads(sched.read_text())["address"]
        with Client(address) as client:
            client.wait_for_workers(1, timeout=300)
            pid = int(next(iter(client.run(os.getpid).values())))
        yield address, pid
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--time", type=float, default=1.0)
    parser.add_argument("--after-logs", type=int, default=20, help="finished runs before the fault")
    parser.add_argument("--dask", action="store_true", help="also the lost Dask worker row")
    parser.add_argument("--out", type=Path, help="write the rows as JSON")
    args = parser.parse_args()
    # Started as a shell's background job, SIGINT would be ignored here and in the bench.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for name, fault in (
            ("Ctrl-C in a terminal (SIGINT to the process group)", "ctrl-c"),
            ("SIGINT to the main process only", "sigint-main"),
            ("SIGTERM to the main process", "sigterm-main"),
            ("one worker killed (SIGKILL)", "kill-worker"),
            ("a planner segfaults (test planner, SIGSEGV)", "segfault"),
        ):
            rows.append(_row(name, fault, args, work))
            print(json.dumps(rows[-1]), flush=True)
        if args.dask:
            with _dask_cluster(work) as (address, pid):
                args.dask_worker_pid = pid
                rows.append(_row("the Dask worker killed (SIGKILL)", "dask-worker", args, work, dask=address))
                print(json.dumps(rows[-1]), flush=True)
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
