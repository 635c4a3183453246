r"""Reproduce the simulation section of the CBF-RRT* paper on the ``paper`` scene.

Runs ``--runs`` (default 20) runs per planner with ``ompl.tools.Benchmark``
(through :func:`cbf_ompl.benchmark.run_benchmark`, so the database opens in
Planner Arena), then writes, into ``--out``:

- ``convergence.png``: the paper's Fig. 5, mean path length against the
  number of vertices and against time with 95% confidence bands;
- ``paper_table.md``: per planner, the median best cost once the tree has
  200, 400 and 800 vertices, the median vertices and time at the first
  solution, and the success rate.

Regenerate the README's figure and table with::

    /work/venv/bin/python benchmarks/paper_simulation.py --out results/paper --jobs 2 \
        --planners rrtstar,cbf-rrt,cbf-rrtstar,adaptive-cbf-rrtstar,cbf-rrtstar-shortcut,adaptive-cbf-rrtstar-shortcut

A quick smoke test (seconds, not a reproduction)::

    /work/venv/bin/python benchmarks/paper_simulation.py --out /tmp/paper --runs 2 --time 1

Vertex-indexed columns need a progress series with vertex counts, which only
our planners record; OMPL's RRT* records best cost over time and its final
vertex count, so those cells read ``n/a`` for it (its time to first
solution is taken from its best-cost series, to within 0.05 s).
"""

from __future__ import annotations

import argparse
import logging
import math
import sqlite3
import sys
from pathlib import Path

import numpy as np

from cbf_ompl.benchmark import run_benchmark

log = logging.getLogger("cbf_ompl.benchmarks.paper_simulation")

#: The planners of the paper's comparison, on the geometric setup.
PLANNERS = ("rrtstar", "cbf-rrt", "cbf-rrtstar", "adaptive-cbf-rrtstar")
#: Vertex counts at which the median cost is reported (the paper's table).
VERTEX_MARKS = (200, 400, 800)


def _median(values: list[float]) -> float | None:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.median(finite)) if finite else None


def table(db: Path) -> list[dict[str, object]]:
    """Rows of the paper's table from a benchmark database."""
    con = sqlite3.connect(db)
    try:
        cols = {r[1] for r in con.execute("PRAGMA table_info(runs)")}
        pcols = {r[1] for r in con.execute("PRAGMA table_info(progress)")}
        fsv = "r.first_solution_vertices" if "first_solution_vertices" in cols else "NULL"
        fst = "r.first_solution_time" if "first_solution_time" in cols else "NULL"
        runs = con.execute(
            f"SELECT r.id, p.name, r.solved, {fsv}, {fst} FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid"
        ).fetchall()
        series: dict[int, list[tuple[float, float]]] = {}
        if {"vertices", "best_cost"} <= pcols:
            for runid, v, c in con.execute(
                "SELECT runid, vertices, best_cost FROM progress WHERE vertices IS NOT NULL ORDER BY runid, time"
            ):
                cost = float(c) if c is not None and str(c) != "inf" else math.inf
                series.setdefault(int(runid), []).append((float(v), cost))
    finally:
        con.close()
    rows: list[dict[str, object]] = []
    for name in sorted({r[1] for r in runs}):
        mine = [r for r in runs if r[1] == name]
        row: dict[str, object] = {"planner": name.split("_", 1)[-1], "runs": len(mine)}
        has_series = any(r[0] in series for r in mine)
        for mark in VERTEX_MARKS:
            if not has_series:
                row[f"cost@{mark}"] = None
                continue
            costs = []
            for r in mine:
                s = series.get(r[0], [])
                # Best cost of the last sample taken with at most `mark`
                # vertices; runs that never reached `mark` do not count.
                if s and s[-1][0] >= mark:
                    at = [c for v, c in s if v <= mark]
                    costs.append(at[-1] if at else math.inf)
            row[f"cost@{mark}"] = _median(costs)
        row["first vertices"] = _median([float(r[3]) for r in mine if r[3] is not None])
        row["first time [s]"] = _median([float(r[4]) for r in mine if r[4] is not None])
        row["success"] = sum(1 for r in mine if r[2]) / len(mine)
        rows.append(row)
    return rows


def markdown(rows: list[dict[str, object]]) -> str:
    """The table as GitHub markdown."""
    if not rows:
        return "(no runs)\n"
    keys = list(rows[0])

    def cell(v: object) -> str:
        if v is None:
            return "n/a"
        if isinstance(v, float):
            return f"{v:.3g}"
        return str(v)

    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(cell(r[k]) for k in keys) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/paper"))
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--time", type=float, default=20.0, help="seconds per run (default 20)")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--robot", default="unicycle")
    parser.add_argument(
        "--planners",
        default=",".join(PLANNERS),
        help=f"comma-separated registry names (default: the paper's comparison, {','.join(PLANNERS)}); "
        "e.g. add cbf-rrtstar-shortcut,adaptive-cbf-rrtstar-shortcut",
    )
    args = parser.parse_args(argv)
    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    summary = run_benchmark(
        ["paper"], args.robot, planners, args.runs, args.time, args.out, jobs=args.jobs, seed=args.seed
    )
    text = markdown(table(Path(summary["database"])))
    (args.out / "paper_table.md").write_text(text, encoding="utf-8")
    sys.stdout.write(text)
    sys.stdout.write(f"figures: {', '.join(summary['figures'])}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
