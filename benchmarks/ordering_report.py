"""The summary, table and figure of ``benchmarks/ordering.py`` (issue 24 target 6), from its run records.

A run record (one JSON line, ``measure == "ordering_run"``) holds one
planner's costs on one scene and seed at every checkpoint: ``cost[i]`` is
the best exact solution's cost at ``checkpoints[i]`` seconds, None where the
run had no exact solution yet (``solved[i]`` False).

The rules, per (scene, checkpoint):

* **Common seeds.** The CBF planners (:data:`CBF_ROLES`, the ones whose
  ordering is the target) are compared over the seeds on which every one of
  them had an exact solution at that checkpoint. A mean over each
  planner's own solved seeds would compare different problems (a planner
  that solves only the easy seeds looks cheap); the solved counts are
  reported beside every mean, so a planner that solves less shows as such.
* **Reference lines** (og.RRTstar, which ignores the dynamics) are averaged
  over the common seeds on which they solved too; their count is given.
* **Interval.** Two-sided 95% Student t-interval of the mean, ``mean ±
  t(0.975, n - 1) s / sqrt(n)`` with the sample standard deviation ``s``
  (``ddof = 1``); none for n < 2. The seeds are independent runs of each
  planner, so the intervals are per planner (planners draw their random
  numbers differently: a seed does not pair runs of two planners).
* **Lowest.** ``adaptive_lowest`` is True when Adaptive CBF-RRT*'s mean is
  strictly below every other CBF planner's mean (None without a common
  seed); ``separated`` is True when Adaptive's upper bound is below every
  other CBF planner's lower bound (None for n < 2).
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "ADAPTIVE",
    "CBF_ROLES",
    "ROLES",
    "draw_figure",
    "mean_interval",
    "read_records",
    "summarise",
    "t_quantile",
    "write_table",
]

#: The planner whose ordering is the target.
ADAPTIVE = "Adaptive CBF-RRT*"
#: The CBF planners compared (the paper's Fig. 5 order, cheapest first).
CBF_ROLES = (ADAPTIVE, "CBF-RRT*", "CBF-RRT")
#: Every role, in drawing order; "RRT*" is og.RRTstar, a reference line.
ROLES = (*CBF_ROLES, "RRT*")
_STYLES = {
    ADAPTIVE: dict(color="tab:blue", ls="-", marker="o"),
    "CBF-RRT*": dict(color="m", ls="-", marker="s"),
    "CBF-RRT": dict(color="tab:green", ls="--", marker="^"),
    "RRT*": dict(color="tab:gray", ls=":", marker="x"),
}


def _two_sided_cdf(t: float, df: int) -> float:
    """P(|T| <= t) for Student's t with ``df`` (integer) degrees of freedom.

    The closed forms of Abramowitz & Stegun 26.7.3 (odd and even ``df``),
    exact for integer ``df`` (no series truncation).
    """
    theta = math.atan(t / math.sqrt(df))
    c2, s = math.cos(theta) ** 2, math.sin(theta)
    if df % 2 == 1:
        term, total = 1.0, 0.0
        if df > 1:
            total = term = math.cos(theta)
            for k in range(3, df - 1, 2):
                term *= c2 * (k - 1) / k
                total += term
        return 2.0 / math.pi * (theta + s * total)
    term = total = 1.0
    for k in range(2, df - 1, 2):
        term *= c2 * (k - 1) / k
        total += term
    return s * total


def t_quantile(df: int, confidence: float = 0.95) -> float:
    """The two-sided ``confidence`` quantile of Student's t: t with P(|T| <= t) = confidence.

    Found by bisection on :func:`_two_sided_cdf` to 1e-12 (t(0.975, 4) =
    2.776, t(0.975, 19) = 2.093).
    """
    if df < 1:
        raise ValueError(f"df must be at least 1, got {df}")
    lo, hi = 0.0, 1.0
    while _two_sided_cdf(hi, df) < confidence:
        hi *= 2.0
    while hi - lo > 1e-12 * max(1.0, hi):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _two_sided_cdf(mid, df) < confidence else (lo, mid)
    return 0.5 * (lo + hi)


def mean_interval(values: Sequence[float]) -> dict[str, Any]:
    """``{"n", "mean", "lo", "hi"}``: the mean and its 95% t-interval (None where undefined)."""
    n = len(values)
    if n == 0:
        return {"n": 0, "mean": None, "lo": None, "hi": None}
    mean = statistics.fmean(values)
    if n < 2:
        return {"n": 1, "mean": mean, "lo": None, "hi": None}
    half = t_quantile(n - 1) * statistics.stdev(values) / math.sqrt(n)
    return {"n": n, "mean": mean, "lo": mean - half, "hi": mean + half}


def read_records(lines: Iterable[str]) -> list[dict[str, Any]]:
    """The run records among JSON lines (other lines, summaries and text are skipped)."""
    import json

    out = []
    for line in lines:
        line = line.strip()
        if line.startswith("{"):
            rec = json.loads(line)
            if rec.get("measure") == "ordering_run":
                out.append(rec)
    return out


def _cost_at(rec: dict[str, Any], checkpoint: float) -> float | None:
    i = [float(c) for c in rec["checkpoints"]].index(float(checkpoint))
    return float(rec["cost"][i]) if rec["solved"][i] else None


def _cell(runs: dict[str, dict[int, dict[str, Any]]], checkpoint: float, seeds: list[int]) -> dict[str, Any]:
    """One (scene, checkpoint): per role the solved count and the mean over the common seeds."""
    cost = {role: {s: _cost_at(r, checkpoint) for s, r in by_seed.items()} for role, by_seed in runs.items()}
    cbf = [role for role in CBF_ROLES if role in cost]
    common = [s for s in seeds if all(cost[role].get(s) is not None for role in cbf)]
    planners = {}
    for role in (r for r in ROLES if r in cost):
        values = [cost[role][s] for s in common if cost[role].get(s) is not None]
        solved = sum(c is not None for c in cost[role].values())
        planners[role] = {"runs": len(cost[role]), "solved": solved, **mean_interval(values)}
    out: dict[str, Any] = {"common_seeds": len(common), "planners": planners}
    others = [planners[r] for r in cbf if r != ADAPTIVE]
    mine = planners.get(ADAPTIVE)
    if mine is None or not others or not common:
        out["adaptive_lowest"] = out["separated"] = None
    else:
        out["adaptive_lowest"] = all(mine["mean"] < o["mean"] for o in others)
        out["separated"] = None if len(common) < 2 else all(mine["hi"] < o["lo"] for o in others)
    out["order"] = sorted(cbf, key=lambda r: planners[r]["mean"]) if common else []
    return out


def summarise(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One summary per (scene, checkpoint), in the records' scene order (see the module docstring)."""
    scenes: dict[str, dict[str, dict[int, dict[str, Any]]]] = {}
    checkpoints: dict[str, list[float]] = {}
    for rec in records:
        if rec.get("error"):
            continue
        scenes.setdefault(rec["scene"], {}).setdefault(rec["role"], {})[int(rec["seed"])] = rec
        marks = checkpoints.setdefault(rec["scene"], [float(c) for c in rec["checkpoints"]])
        if marks != [float(c) for c in rec["checkpoints"]]:
            raise ValueError(f"scene {rec['scene']!r}: runs with different checkpoints")
    out = []
    for scene, runs in scenes.items():
        seeds = sorted({s for by_seed in runs.values() for s in by_seed})
        for c in checkpoints[scene]:
            out.append({"measure": "ordering_summary", "scene": scene, "checkpoint": c, "seeds": len(seeds),
                        **_cell(runs, c, seeds)})
    return out


def _fmt(p: dict[str, Any]) -> str:
    if p["mean"] is None:
        return f"n/a ({p['solved']}/{p['runs']})"
    band = f" [{p['lo']:.2f}, {p['hi']:.2f}]" if p["lo"] is not None else ""
    return f"{p['mean']:.2f}{band} ({p['solved']}/{p['runs']})"


def _yes(v: bool | None) -> str:
    return "n/a" if v is None else ("yes" if v else "no")


def write_table(summary: Sequence[dict[str, Any]], path: Path, header: str = "") -> None:
    """A markdown table per scene: mean [95% t-interval] (solved/runs) per planner and checkpoint."""
    roles = [r for r in ROLES if any(r in s["planners"] for s in summary)]
    lines = [header, ""] if header else []
    lines += ["Mean path length over the seeds every CBF planner solved at that time (n), "
              "95% Student t-interval, (solved/runs) per planner. RRT* (og.RRTstar, no dynamics) is a "
              "reference line, averaged over the same seeds where it solved.", ""]
    for scene in dict.fromkeys(s["scene"] for s in summary):
        rows = [s for s in summary if s["scene"] == scene]
        lines += [f"### {scene}", "", "| time [s] | n | " + " | ".join(roles) + " | Adaptive lowest | separated |",
                  "|---" * (len(roles) + 4) + "|"]
        for s in rows:
            cells = [_fmt(s["planners"][r]) if r in s["planners"] else "n/a" for r in roles]
            lines.append(f"| {s['checkpoint']:g} | {s['common_seeds']} | " + " | ".join(cells)
                         + f" | {_yes(s['adaptive_lowest'])} | {_yes(s['separated'])} |")
        lines.append("")
    cells = [s for s in summary if s["adaptive_lowest"] is not None]
    lines.append(f"Adaptive CBF-RRT* lowest in {sum(bool(s['adaptive_lowest']) for s in cells)} of {len(cells)} "
                 f"(scene, time) cells; intervals separated in {sum(bool(s['separated']) for s in cells)}.")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


#: The lower row's planners: the asymptotically optimal ones, whose curves the top row's CBF-RRT squeezes together.
ZOOM_ROLES = tuple(r for r in ROLES if r != "CBF-RRT")


def _draw_panel(ax: Any, rows: list[dict[str, Any]], roles: Sequence[str]) -> None:
    """Mean cost against time (log axis) with 95% t-bands for ``roles`` on one scene's summary rows."""
    from matplotlib.ticker import NullFormatter

    for role in roles:
        pts = [(s["checkpoint"], s["planners"][role]) for s in rows
               if role in s["planners"] and s["planners"][role]["mean"] is not None]
        if not pts:
            continue
        ax.plot([c for c, _ in pts], [p["mean"] for _, p in pts], label=role, **_STYLES[role])
        band = [(c, p) for c, p in pts if p["lo"] is not None]
        if band:
            ax.fill_between([c for c, _ in band], [p["lo"] for _, p in band], [p["hi"] for _, p in band],
                            color=_STYLES[role]["color"], alpha=0.18, lw=0)
    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xticks([s["checkpoint"] for s in rows], [f"{s['checkpoint']:g}" for s in rows])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("mean path length")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def draw_figure(summary: Sequence[dict[str, Any]], path: Path, title: str = "") -> None:
    """One column per scene: every planner (top) and the optimising planners only (bottom), 95% t-bands."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    scenes = list(dict.fromkeys(s["scene"] for s in summary))
    fig = Figure(figsize=(4.6 * max(1, len(scenes)), 7.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, max(1, len(scenes)), squeeze=False)
    for col, scene in enumerate(scenes):
        rows = [s for s in summary if s["scene"] == scene]
        _draw_panel(axes[0][col], rows, ROLES)
        axes[0][col].set_title(f"{scene} (n = {rows[-1]['common_seeds']} of {rows[-1]['seeds']} at {rows[-1]['checkpoint']:g} s)")
        _draw_panel(axes[1][col], rows, ZOOM_ROLES)
        axes[1][col].set_title(f"{scene}: without CBF-RRT (zoom)")
    what = "Mean path length over the seeds all CBF planners solved, 95% t-interval"
    fig.suptitle(f"{what}\n{title}" if title else what)
    fig.savefig(path, dpi=120)
