"""What the benchmark figures are drawn from: the SQLite database and the ``extras.json`` sidecar.

``cbf_ompl.app.plotting`` draws; this module only reads, so that the figures
of ``cbf-ompl plot DIR/benchmark.db`` are exactly those ``bench`` drew.
"""

from __future__ import annotations

import json
import logging
import math
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import ParameterError
from ..geometry.scene import Scene

__all__ = [
    "REQUIRED_TABLES",
    "read_database",
    "read_extras",
    "read_progress",
    "read_runs",
    "scene_of",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

# Tables every database written by ompl.tools.readBenchmarkLog has.
REQUIRED_TABLES = frozenset({"experiments", "plannerConfigs", "runs"})


def read_runs(con: sqlite3.Connection) -> list[dict[str, Any]]:
    con.row_factory = sqlite3.Row
    cols = {r[1] for r in con.execute("PRAGMA table_info(runs)")}
    want = [c for c in ("best_cost", "solution_length", "solution_path_length", "graph_states", "time", "solved",
                        "first_solution_time", "first_solution_vertices", "status") if c in cols]
    sel = ", ".join(f"r.{c}" for c in want)
    rows = con.execute(
        f"SELECT r.id AS runid, p.name AS planner, e.name AS experiment, {sel} FROM runs r "
        "JOIN plannerConfigs p ON p.id = r.plannerid JOIN experiments e ON e.id = r.experimentid"
    ).fetchall()
    return [dict(r) for r in rows]


def read_progress(con: sqlite3.Connection) -> dict[int, FloatArray]:
    cols = {r[1] for r in con.execute("PRAGMA table_info(progress)")}
    if "best_cost" not in cols:
        return {}
    vcol = "vertices" if "vertices" in cols else None
    sel = f"runid, time, best_cost{', ' + vcol if vcol else ', NULL'}"
    out: dict[int, list[tuple[float, float, float]]] = {}
    for runid, t, c, v in con.execute(f"SELECT {sel} FROM progress ORDER BY runid, time"):
        cost = math.inf if c is None else float(c)
        out.setdefault(int(runid), []).append((float(t), cost, math.nan if v is None else float(v)))
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}


def read_database(db: Path) -> tuple[list[dict[str, Any]], dict[int, FloatArray]]:
    """The runs and the progress series of the benchmark database ``db`` (opened read-only).

    Raises
    ------
    ParameterError
        On field ``db`` if the file is missing, is no SQLite database, lacks
        a table of :data:`REQUIRED_TABLES` or has no runs.
    """
    if not db.is_file():
        raise ParameterError("db", str(db), "no such file")
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
        try:
            tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type IN ('table', 'view')")}
            missing = sorted(REQUIRED_TABLES - tables)
            if missing:
                reason = f"not a benchmark database (no table {', '.join(missing)}; written by 'cbf-ompl bench'?)"
                raise ParameterError("db", str(db), reason)
            runs = read_runs(con)
            prog = read_progress(con)
        finally:
            con.close()
    except sqlite3.DatabaseError as e:
        raise ParameterError("db", str(db), f"not a benchmark database ({e})") from e
    if not runs:
        raise ParameterError("db", str(db), "the benchmark database has no runs")
    return runs, prog


def read_extras(extras_path: Path) -> dict[str, Any]:
    """The bench's ``extras.json`` sidecar; empty (with a warning) when missing, unreadable or not an object."""
    if not extras_path.is_file():
        return {}
    try:
        loaded = json.loads(extras_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        log.warning("ignoring unreadable %s (%s): no path or tree figures", extras_path, e)
        return {}
    if not isinstance(loaded, dict):
        log.warning("ignoring %s: not a JSON object", extras_path)
        return {}
    return loaded


def scene_of(extras: dict[str, Any]) -> Scene | None:
    data = extras.get("scene")
    if data is None:
        return None
    try:
        return Scene.from_dict(data)
    except Exception:  # noqa: BLE001 - a stale sidecar only loses the scene plots
        log.warning("could not rebuild the scene from extras.json; skipping scene figures")
        return None
