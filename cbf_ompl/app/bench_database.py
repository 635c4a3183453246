"""The results of a bench on disk: crash logs, and the logs merged into ``benchmark.db``.

Every run writes its own OMPL Benchmark log (:mod:`cbf_ompl.app.bench_runs`);
a run whose worker died gets a one-run log with OMPL's CRASH status
(:func:`write_crash_log`) in its place. :func:`merge_logs` reads all of them
with OMPL's own reader (``ompl.tools.readBenchmarkLog``) into one SQLite
database, the format Planner Arena opens; the queries here read back what
the summary and the figures need.
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import socket
import sqlite3
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path

from .bench_runs import RUN_SEED, planner_settings, run_information
from .bench_workers import Crash

__all__ = [
    "first_solution_times",
    "merge_existing_logs",
    "merge_logs",
    "run_counts",
    "write_crash_log",
]

log = logging.getLogger(__name__)

#: OMPL's ``status`` enum as Benchmark writes it; CRASH is value 7.
_STATUS_ENUM = (
    "status|Unknown status|Invalid start|Invalid goal|Unrecognized goal type|Timeout|"
    "Approximate solution|Exact solution|Crash|Unknown status|Unknown status"
)
_CRASH = 7


def write_crash_log(crash: Crash, versions: dict[str, str | None]) -> Path:
    """Write a run whose worker died in it as a one-run OMPL log with status CRASH (7).

    The log has no experiment properties (see :mod:`cbf_ompl.app.bench_runs`),
    the setup text's run information and the planner settings that a
    finished run gets, and the run columns
    ``status`` (7), ``solved`` (0), ``time`` (until the death was seen),
    ``run seed``, ``crash signal`` and ``crash exit code``. OMPL's reader takes it like any other log.

    Returns
    -------
    Path
        The log, beside the run's would-be log, named ``*.crash.log``.
    """
    task = crash.task
    settings = planner_settings(task, versions)
    elapsed = crash.elapsed if math.isfinite(crash.elapsed) else math.nan
    columns = {
        "crash exit code INTEGER": "nan" if crash.exit_code is None else str(crash.exit_code),
        "crash signal INTEGER": "nan" if crash.signal is None else str(crash.signal),
        RUN_SEED: str(task.run_seed),
        "solved BOOLEAN": "0",
        "status ENUM": str(_CRASH),
        "time REAL": repr(elapsed),
    }
    lines = [
        f"OMPL version {versions.get('ompl') or '0.0.0'}",
        f"Experiment {task.experiment}",
        "0 experiment properties",
        f"Running on {socket.gethostname()}",
        f"Starting at {datetime.now().strftime('%Y-%m-%d %H:%M:%S')}",
        "<<<|",
        f"{task.describe()}: the worker {crash.cause()} during the run; only this record is left of it.",
        *run_information(task, versions).splitlines(),
        "|>>>",
        f"{task.run_seed} is the random seed",
        f"{task.time_limit} seconds per run",
        "8192 MB per run",
        "1 runs per planner",
        f"{0.0 if math.isnan(elapsed) else elapsed} seconds spent to collect the data",
        "1 enum type",
        _STATUS_ENUM,
        "1 planners",
        task.label,
        f"{len(settings)} common properties",
        *(f"{k} = {v}" for k, v in sorted(settings.items())),
        f"{len(columns)} properties for each run",
        *sorted(columns),
        "1 runs",
        "".join(f"{columns[k]}; " for k in sorted(columns)),
        ".",
    ]
    path = task.log_path.with_name(task.log_path.stem + ".crash.log")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def merge_existing_logs(out_dir: Path) -> Path | None:
    """Build ``out_dir/benchmark.db`` from whatever logs ``out_dir/logs`` holds.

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
    """Read all logs into one fresh database with OMPL's reader and compute its views.

    Parameters
    ----------
    db
        The database file; an existing one is replaced.
    logs
        OMPL Benchmark log files (finished runs and crash logs alike).
    """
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


def run_counts(db: Path) -> dict[str, int]:
    """Runs per planner configuration name in the database ``db``."""
    con = sqlite3.connect(db)
    try:
        return dict(
            con.execute(
                "SELECT p.name, COUNT(*) FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid GROUP BY p.name"
            ).fetchall()
        )
    finally:
        con.close()


def first_solution_times(db: Path) -> dict[str, float]:
    """First-solution times of stock runs from their progress series (for plots).

    Returns
    -------
    dict
        Run id (as text) -> the earliest progress time [s] with a finite
        ``best_cost``; empty when the database has no ``best_cost`` column.
    """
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
