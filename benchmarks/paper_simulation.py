r"""Reproduce the simulation section (§VI) of the CBF-RRT* paper, twice: paper preset and defaults.

Both configurations run on the ``paper`` scene with the unicycle, ``--runs``
(default 20) runs of ``--time`` seconds per planner, through
``ompl.tools.Benchmark`` (:func:`cbf_ompl.app.benchmark.run_benchmark`):

``paper``
    ``rrtstar``, ``cbf-rrt-paper``, ``cbf-rrtstar-paper``,
    ``adaptive-cbf-rrtstar-paper`` (``preset="paper"``, every choice as the
    paper states it) and ``exact-clf-cbf-qp`` (the paper's exact motion
    planner: one CLF-CBF-QP steering from start to goal).
``defaults``
    ``rrtstar``, ``cbf-rrt``, ``cbf-rrtstar``, ``adaptive-cbf-rrtstar`` and
    ``exact-clf-cbf-qp``.

Written into ``--out/<config>/``: ``fig3a_paths.png`` (every planner's best
path on one plot, Fig. 3a), ``adaptation.png`` (density level sets and elite
samples at each CEM iteration of one run, KL on each panel, Fig. 4),
``convergence.png`` (mean path length against vertices and time with 95%
bands, Fig. 5), ``table.md`` (per planner); and ``--out/claims.md``, the
claims of §VI with both configurations' results side by side. The
databases and logs stay in ``--work``.

The paper gives its results as figures and sentences, not as a table; the
claims checked are the sentences of §VI and the captions of Figs. 4 and 5.

Command used for ``docs/paper`` (22 minutes wall on 2 cores shared with other jobs)::

    nice -n 10 python benchmarks/paper_simulation.py --out docs/paper --work results/paper-repro \
        --runs 20 --time 15 --jobs 2

A quick smoke test (not a reproduction)::

    python benchmarks/paper_simulation.py --out /tmp/paper --work /tmp/paper-work --runs 2 --time 1
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import shutil
import sqlite3
import sys
from pathlib import Path
from typing import Any

import numpy as np

from cbf_ompl.app.benchmark import run_benchmark

log = logging.getLogger("cbf_ompl.benchmarks.paper_simulation")

#: Role in the paper's comparison -> registry name, per configuration.
CONFIGS: dict[str, dict[str, str]] = {
    "paper": {
        "RRT*": "rrtstar",
        "CBF-RRT": "cbf-rrt-paper",
        "CBF-RRT*": "cbf-rrtstar-paper",
        "Adaptive CBF-RRT*": "adaptive-cbf-rrtstar-paper",
        "exact CLF-CBF-QP": "exact-clf-cbf-qp",
    },
    "defaults": {
        "RRT*": "rrtstar",
        "CBF-RRT": "cbf-rrt",
        "CBF-RRT*": "cbf-rrtstar",
        "Adaptive CBF-RRT*": "adaptive-cbf-rrtstar",
        "exact CLF-CBF-QP": "exact-clf-cbf-qp",
    },
}
#: Vertex counts at which the planners are compared (Fig. 5).
VERTEX_MARKS = (200, 400, 800)
#: Styles of Fig. 3a, after the paper's caption.
_STYLES = {
    "RRT*": dict(color="tab:gray", ls=":", lw=1.5),
    "CBF-RRT": dict(color="tab:green", ls="--", lw=1.8),
    "CBF-RRT*": dict(color="m", ls="-", lw=1.0, marker="s", markevery=25, ms=4),
    "Adaptive CBF-RRT*": dict(color="tab:blue", ls="-", lw=2.2),
    "exact CLF-CBF-QP": dict(color="m", ls="-", lw=1.0, marker="^", markevery=10, ms=5),
}


def _col(cols: set[str], name: str) -> str:
    return f'r."{name}"' if name in cols else "NULL"


def read_runs(db: Path) -> tuple[list[dict[str, Any]], dict[int, list[tuple[float, float]]]]:
    """Runs (label, solved, first-solution vertices, CEM record, final cost) and vertex/cost series."""
    con = sqlite3.connect(db)
    try:
        cols = {r[1] for r in con.execute("PRAGMA table_info(runs)")}
        pcols = {r[1] for r in con.execute("PRAGMA table_info(progress)")}
        names = ["first_solution_vertices", "cem_iterations", "density_converged_vertices", "kl_at_stop",
                 "best_cost", "graph_states"]
        sel = ", ".join(_col(cols, n) for n in names)
        rows = con.execute(
            f"SELECT r.id, p.name, r.solved, {sel} FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid"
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
    runs = []
    for r in rows:
        d = dict(zip(["id", "label", "solved", *names], r))
        d["label"] = str(d["label"]).split("_", 1)[-1]
        runs.append(d)
    return runs, series


def _finite(values: list[Any]) -> list[float]:
    return [float(v) for v in values if v is not None and math.isfinite(float(v))]


def cost_at(series: list[tuple[float, float]], mark: float) -> float | None:
    """Best cost once the tree has ``mark`` vertices (inf: no path yet); None if the run never got there."""
    if not series or series[-1][0] < mark:
        return None
    at = [c for v, c in series if v <= mark]
    return at[-1] if at else math.inf


def summarise(runs: list[dict[str, Any]], series: dict[int, list[tuple[float, float]]], label: str) -> dict[str, Any]:
    """Per-planner numbers of the claims table."""
    mine = [r for r in runs if r["label"] == label]
    out: dict[str, Any] = {"runs": len(mine), "solved": sum(1 for r in mine if r["solved"])}
    fsv = _finite([r["first_solution_vertices"] for r in mine])
    out["first_vertices_median"] = float(np.median(fsv)) if fsv else None
    out["first_vertices_range"] = (min(fsv), max(fsv)) if fsv else None
    for mark in VERTEX_MARKS:
        at = [cost_at(series.get(r["id"], []), mark) for r in mine]
        reached = [c for c in at if c is not None]
        solved = _finite(reached)
        out[f"cost@{mark}"] = float(np.mean(solved)) if solved else None
        out[f"solved@{mark}"] = (len(solved), len(reached))
    final = _finite([r["best_cost"] for r in mine])
    out["cost_end"] = float(np.mean(final)) if final else None
    verts = _finite([r["graph_states"] for r in mine])
    out["vertices_end"] = float(np.median(verts)) if verts else None
    conv = _finite([r["density_converged_vertices"] for r in mine])
    out["converged_runs"] = len(conv)
    out["converged_vertices_mean"] = float(np.mean(conv)) if conv else None
    cem = _finite([r["cem_iterations"] for r in mine if r["density_converged_vertices"] is not None])
    out["cem_iterations_median"] = float(np.median(cem)) if cem else None
    cem_all = _finite([r["cem_iterations"] for r in mine])
    out["cem_iterations_all_median"] = float(np.median(cem_all)) if cem_all else None
    kl = _finite([r["kl_at_stop"] for r in mine])
    out["kl_median"] = float(np.median(kl)) if kl else None
    return out


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.{digits}g}" if abs(v) < 1000 else f"{v:,.0f}"
    return str(v)


def _label_of(config: str, role: str) -> str:
    from cbf_ompl.app.planners import get_spec

    return get_spec(CONFIGS[config][role]).label


def ordering(summary: dict[str, dict[str, Any]], key: str) -> list[tuple[str, float]]:
    """Roles with a value for ``key``, cheapest first (the exact planner has no vertex series)."""
    vals = [(role, s[key]) for role, s in summary.items() if s.get(key) is not None and role != "exact CLF-CBF-QP"]
    return sorted(vals, key=lambda t: t[1])


def _order_text(order: list[tuple[str, float]], summary: dict[str, dict[str, Any]], key: str) -> str:
    if not order:
        return "n/a"
    parts = []
    for role, v in order:
        n = summary[role].get(key.replace("cost", "solved"))
        parts.append(f"{role} {v:.2f}" + (f" ({n[0]}/{n[1]})" if isinstance(n, tuple) else ""))
    return " < ".join(parts)


def claims(summaries: dict[str, dict[str, dict[str, Any]]]) -> list[tuple[str, dict[str, str], dict[str, bool]]]:
    """(claim, result text per config, reproduced per config) for every checked claim of §VI."""
    out: list[tuple[str, dict[str, str], dict[str, bool]]] = []

    def add(claim: str, fn: Any) -> None:
        texts, ok = {}, {}
        for config, summary in summaries.items():
            texts[config], ok[config] = fn(summary)
        out.append((claim, texts, ok))

    def first_after_200(role: str) -> Any:
        def fn(s: dict[str, dict[str, Any]]) -> tuple[str, bool]:
            m = s[role]["first_vertices_median"]
            rng = s[role]["first_vertices_range"]
            text = "no solution" if m is None else f"median {m:.0f} (range {rng[0]:.0f}-{rng[1]:.0f}; {s[role]['solved']}/{s[role]['runs']} solved)"
            return text, m is not None and m > 200
        return fn

    add("CBF-RRT finds a path only after the 200th vertex", first_after_200("CBF-RRT"))
    add("CBF-RRT* finds a path only after the 200th vertex", first_after_200("CBF-RRT*"))

    def adaptive_first(s: dict[str, dict[str, Any]]) -> tuple[str, bool]:
        a = s["Adaptive CBF-RRT*"]["first_vertices_median"]
        others = [s[r]["first_vertices_median"] for r in ("CBF-RRT", "CBF-RRT*")]
        if a is None:
            return "no solution", False
        text = f"median {a:.0f} vertices (CBF-RRT {_fmt(others[0])}, CBF-RRT* {_fmt(others[1])})"
        # "Fewer" by a margin: one vertex less is the same vertex count in effect.
        return text, all(o is None or a < 0.9 * o for o in others)

    add("Adaptive CBF-RRT* finds a path as soon as extToGoal reaches the goal, with fewer vertices than the others "
        "(at least 10% fewer)",
        adaptive_first)

    def converged(s: dict[str, dict[str, Any]]) -> tuple[str, bool]:
        a = s["Adaptive CBF-RRT*"]
        if not a["converged_runs"]:
            return f"never converged (0/{a['runs']} runs; median {_fmt(a['cem_iterations_all_median'])} CEM iterations)", False
        m = a["converged_vertices_mean"]
        # Reproduced: within a factor 1.5 of the paper's 392.
        return f"{m:.0f} vertices on average ({a['converged_runs']}/{a['runs']} runs converged)", 392 / 1.5 <= m <= 1.5 * 392

    add("The density converges after 392 vertices on average (20 runs)", converged)

    def cem(s: dict[str, dict[str, Any]]) -> tuple[str, bool]:
        a = s["Adaptive CBF-RRT*"]
        if not a["converged_runs"]:
            return "no stop", False
        it, kl = a["cem_iterations_median"], a["kl_median"]
        return f"median {it:.0f} iterations, median KL at the stop {_fmt(kl, 2)}", it is not None and abs(it - 4) <= 1

    add("The CEM stops after 4 iterations, KL 0.06 between the last two", cem)

    for mark in VERTEX_MARKS:
        key = f"cost@{mark}"

        def order_fn(s: dict[str, dict[str, Any]], key: str = key) -> tuple[str, bool]:
            o = ordering(s, key)
            return _order_text(o, s, key), bool(o) and o[0][0] == "Adaptive CBF-RRT*"

        add(f"Mean path length at {mark} vertices: Adaptive CBF-RRT* lowest (Fig. 5)", order_fn)

    def end_fn(s: dict[str, dict[str, Any]]) -> tuple[str, bool]:
        o = [(r, v) for r, v in ordering(s, "cost_end") if r != "RRT*"]
        text = _order_text(o, s, "cost_end") + f"; RRT* {_fmt(s['RRT*']['cost_end'], 4)}"
        return text, bool(o) and o[0][0] == "Adaptive CBF-RRT*"

    add("Mean path length at the end: Adaptive CBF-RRT* lowest of the CBF planners (Fig. 5)", end_fn)

    def exact_fn(s: dict[str, dict[str, Any]]) -> tuple[str, bool]:
        e = s["exact CLF-CBF-QP"]
        return f"{e['solved']}/{e['runs']} runs reach the goal", e["solved"] > 0

    add("The CLF-CBF-QP exact motion planner produces a path to the goal (Fig. 3a)", exact_fn)
    return out


def claims_markdown(rows: list[tuple[str, dict[str, str], dict[str, bool]]], budget: str) -> str:
    yn = {True: "yes", False: "no"}
    lines = [
        f"Per-run budget: {budget}.",
        "",
        "| claim of the paper (§VI) | paper preset result | default result | reproduced (preset / defaults) |",
        "|---|---|---|---|",
    ]
    for claim, texts, ok in rows:
        cells = [t.replace("*", "\\*") for t in (claim, texts["paper"], texts["defaults"])]
        lines.append(f"| {' | '.join(cells)} | {yn[ok['paper']]} / {yn[ok['defaults']]} |")
    return "\n".join(lines) + "\n"


def table_markdown(summary: dict[str, dict[str, Any]], config: str) -> str:
    head = ["planner", "registry name", "solved", "1st-solution vertices (median)"]
    head += [f"mean cost @{m} (solved/reached)" for m in VERTEX_MARKS]
    head += ["mean cost at the end", "vertices at the end (median)", "CEM iterations", "density converged (runs, mean vertices)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for role, s in summary.items():
        cells = [role, CONFIGS[config][role], f"{s['solved']}/{s['runs']}", _fmt(s["first_vertices_median"])]
        for m in VERTEX_MARKS:
            n = s[f"solved@{m}"]
            cells.append(f"{_fmt(s[f'cost@{m}'], 4)} ({n[0]}/{n[1]})")
        cells += [_fmt(s["cost_end"], 4), _fmt(s["vertices_end"]), _fmt(s["cem_iterations_all_median"]),
                  f"{s['converged_runs']}, {_fmt(s['converged_vertices_mean'])}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def fig3a(work: Path, out: Path, config: str) -> Path | None:
    """Every planner's best path on one plot (the paper's Fig. 3a)."""
    from cbf_ompl.app.plotting import draw_scene, new_figure
    from cbf_ompl.geometry.scene import Scene

    extras = json.loads((work / "extras.json").read_text(encoding="utf-8"))
    if not extras.get("scene"):
        return None
    scene = Scene.from_dict(extras["scene"])
    fig = new_figure(7.0, 7.0)
    ax = fig.add_subplot(1, 1, 1)
    draw_scene(ax, scene)
    best = extras.get("best", {})
    for role in CONFIGS[config]:
        b = best.get(_label_of(config, role))
        if b and b.get("path"):
            xy, label = np.asarray(b["path"], dtype=float), f"{role} ({b['cost']:.2f} m)"
        elif role == "exact CLF-CBF-QP":
            # A failed attempt has no solution in the database: draw where it got stuck.
            xy, label = _exact_attempt(scene, config), f"{role} (stuck, no path)"
        else:
            continue
        ax.plot(xy[:, 0], xy[:, 1], label=label, **_STYLES[role])
    ax.legend(loc="upper left", fontsize="small")
    ax.set_title(f"Fig. 3a: best paths ({config})")
    path = out / "fig3a_paths.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return path


def _exact_attempt(scene: Any, config: str) -> np.ndarray:
    """The exact planner's (deterministic) attempt on ``scene``, solved or not."""
    import cbf_ompl
    from cbf_ompl.app.planners import build

    setup, planner = build(CONFIGS[config]["exact CLF-CBF-QP"], scene, cbf_ompl.make_robot("unicycle"), seed=1)
    setup.solve(10.0)
    states = planner.solution_states()
    return np.zeros((0, 2)) if states is None else np.asarray(states)[:, :2]


def run_config(config: str, args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """Benchmark one configuration; write its figures and table; return the per-role summary."""
    work = args.work / config
    out = args.out / config
    out.mkdir(parents=True, exist_ok=True)
    planners = list(CONFIGS[config].values())
    if args.redraw:
        summary: dict[str, Any] = {"database": str(work / "benchmark.db"), "wall_time": 0.0}
    else:
        summary = run_benchmark(
            ["paper"], args.robot, planners, args.runs, args.time, work, jobs=args.jobs, seed=args.seed
        )
    for name in ("convergence.png", "adaptation.png", "paths.png", "success.png"):
        if (work / name).is_file():
            shutil.copy(work / name, out / name)
    fig3a(work, out, config)
    runs, series = read_runs(Path(summary["database"]))
    per_role = {role: summarise(runs, series, _label_of(config, role)) for role in CONFIGS[config]}
    (out / "table.md").write_text(table_markdown(per_role, config), encoding="utf-8")
    log.info("%s: %.0f s wall", config, summary["wall_time"])
    return per_role


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("docs/paper"), help="figures and tables")
    parser.add_argument("--work", type=Path, default=Path("results/paper-repro"), help="databases and logs")
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--time", type=float, default=15.0, help="seconds per run (default 15)")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--robot", default="unicycle")
    parser.add_argument("--configs", default="paper,defaults", help="comma-separated: paper, defaults")
    parser.add_argument("--redraw", action="store_true", help="no new runs: redraw and re-tabulate --work's results")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    configs = [c.strip() for c in args.configs.split(",") if c.strip()]
    summaries = {c: run_config(c, args) for c in configs}
    text = ""
    if set(summaries) == set(CONFIGS):
        budget = f"{args.time:g} s per run, {args.runs} runs per planner, --jobs {args.jobs}"
        text = claims_markdown(claims(summaries), budget)
        (args.out / "claims.md").write_text(text, encoding="utf-8")
    (args.out / "summary.json").write_text(json.dumps(summaries, indent=1, default=str), encoding="utf-8")
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
