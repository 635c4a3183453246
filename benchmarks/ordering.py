"""Issue 24 target 6: the paper's ordering of mean path length (Fig. 5) against wall time, with 95% intervals.

The paper (§VI, Fig. 5) orders mean path length Adaptive CBF-RRT* <
CBF-RRT* < CBF-RRT on its scene with the unicycle. This script measures
that ordering at our speed: ``adaptive-cbf-rrtstar``, ``cbf-rrtstar`` and
``cbf-rrt`` (defaults; ``--preset paper``: the ``-paper`` registry planners),
plus og.RRTstar (``rrtstar``) as a reference line (it ignores the dynamics,
so it is not part of the ordering), on ``paper``, ``clutter`` and
``ellipses`` (``--scenes``), ``--seeds`` seeds, one ``--time`` second run per
(planner, scene, seed), the cost read at each of ``--checkpoints``.

How the cost at a checkpoint is read
------------------------------------
One run per (planner, scene, seed), its solve sliced at the checkpoints: the
run's clock starts after ``ss.setup()``, ``ss.solve`` is called until ``t0 +
c`` for each checkpoint ``c`` in turn (each call continues the same tree:
OMPL's planners and ours keep their tree between solves without a
``clear``), and after each call the cost is the problem definition's best
exact solution (``pdef.hasExactSolution()``, ``ss.getSolutionPath().cost``)
-- what the planner had reported to the problem definition by that time. Why
not the alternatives: the problem definition's intermediate-solution
callback is what OMPL offers, but the 2.0.1 wheel refuses a Python callable
for it (TypeError, DEVELOPERS.md); ``ompl.tools.Benchmark``'s progress
properties come from a C++ thread that our Python planner cannot serve
(``getPlannerProgressProperties`` is not bound), and reading its own
progress list instead would measure og.RRTstar and ours differently; a
Python termination condition polling each planner every iteration would read
each one's internal number (og.RRTstar's ``bestCost()``, our tree's
``best_cost``), not the solution it hands over. Slicing asks every planner
the same question through OMPL's own interface and does not change what a
run grows: bounded by iterations instead of time, one solve and five
continued ones grow the same tree to the same cost, for all four planners
(``tests/test_ordering_bench.py``). What it costs is a few extra solve
returns per run (five with the default checkpoints); their time is inside
the run's clock, so the later slices are shorter by it. The cost read at a
checkpoint is the one the planner hands over when its solve ends then
(og.RRTstar adds its solution to the problem definition only at the end of a
solve; ours reports improvements paced during a solve and its best at the
end). ``read_at`` in each record is when the cost was read (a slice's solve
may end a little after its checkpoint; the summary gives the largest
lateness).

A planner that stops at its first exact solution (a registry planner that is
not ``optimizing``, e.g. og.RRT) is not called again: it keeps that cost for
the later checkpoints. ``cbf-rrt`` (ours, no rewiring) is not such a
planner: it keeps growing its tree to ``--time`` and may reach the goal
again by a shorter branch, so its cost can still fall.

Output: one JSON line per run (``measure: ordering_run``: planner, role,
scene, seed, checkpoints, cost per checkpoint or null, solved flags,
``read_at``, the number of solve calls ``solves``), then one
``ordering_summary`` line per (scene, checkpoint): mean, 95% t-interval and
solved counts per planner over the seeds every CBF planner solved at that
checkpoint, whether Adaptive CBF-RRT* is lowest and whether its interval
separates (the rules: :mod:`ordering_report`), and the figure (``--out``)
and markdown table (``--table``). ``--redraw FILE`` makes the summary,
figure and table from saved lines without new runs.

Runs are interleaved per (scene, seed), the planners' order rotated from
seed to seed, and handed to ``--jobs`` worker processes in that order, so
the machine's load meets every planner alike. Each worker first solves
briefly once with every planner (``--warmup`` seconds) so lazy imports and
first-call costs fall outside every measured run. Seeds go through OMPL's
RNG (:func:`cbf_ompl.app.planners.build`).

Usage::

    # the full measurement (240 runs of 10 s on 2 workers: about 21 min wall on 2 quiet cores)
    nice -n 10 python benchmarks/ordering.py --out ordering.png --table ordering.md > ordering.jsonl
    # a smoke run
    python benchmarks/ordering.py --seeds 2 --time 2 --out /tmp/o.png --table /tmp/o.md   # read at 0.5, 1, 2 s
    python benchmarks/ordering.py --redraw ordering.jsonl --out ordering.png --table ordering.md
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ordering_report import draw_figure, read_records, summarise, write_table  # noqa: E402

#: Registry names per role, per ``--preset``; "RRT*" is the reference line.
PLANNERS: dict[str, dict[str, str]] = {
    "default": {"Adaptive CBF-RRT*": "adaptive-cbf-rrtstar", "CBF-RRT*": "cbf-rrtstar", "CBF-RRT": "cbf-rrt",
                "RRT*": "rrtstar"},
    "paper": {"Adaptive CBF-RRT*": "adaptive-cbf-rrtstar-paper", "CBF-RRT*": "cbf-rrtstar-paper",
              "CBF-RRT": "cbf-rrt-paper", "RRT*": "rrtstar"},
}
SCENES = ("paper", "clutter", "ellipses")
CHECKPOINTS = (0.5, 1.0, 2.0, 5.0, 10.0)
# Restarts of the worker pool after a worker died, before the remaining runs are given up.
_MAX_RESTARTS = 3


def tasks(preset: str, scenes: list[str], seeds: int, robot: str, checkpoints: list[float]) -> list[dict[str, Any]]:
    """Every run, interleaved per (scene, seed) with the planners' order rotated by the seed."""
    roles = list(PLANNERS[preset].items())
    out = []
    for scene in scenes:
        for seed in range(1, seeds + 1):
            k = (seed - 1) % len(roles)
            for role, name in roles[k:] + roles[:k]:
                out.append({"planner": name, "role": role, "preset": preset, "scene": scene, "robot": robot,
                            "seed": seed, "checkpoints": checkpoints})
    return out


def measure(task: dict[str, Any]) -> dict[str, Any]:
    """One run: the best exact solution's cost at every checkpoint (see the module docstring)."""
    from cbf_ompl.app.planners import build, get_spec
    from cbf_ompl.geometry.builtin_scenes import load_scene
    from cbf_ompl.robots import robot_for_scene

    scene = load_scene(task["scene"])
    spec = get_spec(task["planner"])
    ss, _ = build(task["planner"], scene, robot_for_scene(task["robot"], scene), seed=int(task["seed"]))
    ss.setup()
    obj, pdef = ss.getOptimizationObjective(), ss.getProblemDefinition()
    cost, solved, read_at, status = [], [], [], None
    stopped, solves = False, 0
    t0 = time.perf_counter()
    for c in task["checkpoints"]:
        left = t0 + float(c) - time.perf_counter()
        if left > 0 and not stopped:
            status = str(ss.solve(left))
            solves += 1
        exact = bool(pdef.hasExactSolution())
        read_at.append(time.perf_counter() - t0)
        cost.append(float(ss.getSolutionPath().cost(obj).value()) if exact else None)
        solved.append(exact)
        # A planner that returns at its first exact solution would only start a new search.
        stopped = stopped or (exact and not spec.optimizing)
    return {"measure": "ordering_run", **task, "cost": cost, "solved": solved, "read_at": read_at, "status": status,
            "solves": solves}


def warm_up(planners: list[str], scene: str, robot: str, seconds: float) -> None:
    """Solve ``seconds`` once with every planner, so lazy imports and first calls precede the measured runs."""
    from cbf_ompl._logging import configure_logging

    configure_logging(-1)
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    if seconds <= 0:
        return
    from cbf_ompl.app.planners import build
    from cbf_ompl.geometry.builtin_scenes import load_scene
    from cbf_ompl.robots import robot_for_scene

    s = load_scene(scene)
    for name in planners:
        build(name, s, robot_for_scene(robot, s), seed=1)[0].solve(seconds)


def _guarded(task: dict[str, Any]) -> dict[str, Any]:
    try:
        return measure(task)
    except Exception as e:  # noqa: BLE001 - one failed run is a record, not the end of the benchmark
        return {"measure": "ordering_run", **task, "error": repr(e)}


def _pool(jobs: int, warm: tuple[Any, ...]) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn"), initializer=warm_up,
                               initargs=warm)


def run_all(todo: list[dict[str, Any]], jobs: int, warmup: float) -> list[dict[str, Any]]:
    """Run every task, printing each record as it ends; a dead worker restarts the pool (at most a few times)."""
    warm = (list(dict.fromkeys(t["planner"] for t in todo)), todo[0]["scene"], todo[0]["robot"], warmup)
    records: list[dict[str, Any]] = []
    if jobs <= 1:
        warm_up(*warm)
        for task in todo:
            records.append(_guarded(task))
            print(json.dumps(records[-1]), flush=True)
        return records
    left, restarts = list(todo), 0
    while left:
        with _pool(jobs, warm) as pool:
            futures = {pool.submit(_guarded, t): i for i, t in enumerate(left)}
            done: set[int] = set()
            try:
                for fut in as_completed(futures):
                    records.append(fut.result())
                    done.add(futures[fut])
                    print(json.dumps(records[-1]), flush=True)
            except BrokenProcessPool:
                restarts += 1
        left = [t for i, t in enumerate(left) if i not in done]
        if left and restarts > _MAX_RESTARTS:
            for t in left:
                records.append({"measure": "ordering_run", **t, "error": "worker pool died"})
                print(json.dumps(records[-1]), flush=True)
            break
    return records


def report(records: list[dict[str, Any]], out: Path | None, table: Path | None, header: str) -> list[dict[str, Any]]:
    """Print the summary lines; write the figure and the table where asked."""
    summary = summarise(records)
    for line in summary:
        print(json.dumps(line), flush=True)
    late = [r["read_at"][i] - float(c) for r in records if not r.get("error") for i, c in enumerate(r["checkpoints"])]
    crashed = sum(bool(r.get("error")) for r in records)
    print(json.dumps({"measure": "ordering_totals", "runs": len(records), "lost_runs": crashed,
                      "max_read_lateness_s": max(late, default=None)}), flush=True)
    if out is not None:
        draw_figure(summary, out, header)
    if table is not None:
        write_table(summary, table, f"<!-- {header} -->" if header else "")
    return summary


def _check_problems(scenes: list[str], robot: str) -> None:
    """Load every scene and the robot on it, so a bad name fails before the first run."""
    from cbf_ompl.geometry.builtin_scenes import load_scene
    from cbf_ompl.robots import robot_for_scene

    if not scenes:
        raise ValueError("--scenes names no scene")
    for name in scenes:
        scene = load_scene(name)
        scene.check_problem(robot_for_scene(robot, scene).state_dim)


def _floats(text: str) -> list[float]:
    return sorted({float(x) for x in text.split(",") if x.strip()})


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", choices=sorted(PLANNERS), default="default", help="the CBF planners' settings")
    ap.add_argument("--robot", default="unicycle")
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--seeds", type=int, default=20, help="seeds 1..N per scene")
    ap.add_argument("--time", type=float, default=10.0, help="each run's length [s]")
    ap.add_argument("--checkpoints", default=None,
                    help="times [s], comma-separated (default: those of 0.5, 1, 2, 5, 10 up to --time)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (1: in this process)")
    ap.add_argument("--warmup", type=float, default=0.3, help="each worker's warm-up solve per planner [s]")
    ap.add_argument("--out", type=Path, default=None, help="the figure (PNG)")
    ap.add_argument("--table", type=Path, default=None, help="the markdown table")
    ap.add_argument("--redraw", type=Path, default=None, help="saved JSON lines: summarise and draw, no runs")
    args = ap.parse_args(argv)
    if args.redraw is not None:
        records = read_records(args.redraw.read_text(encoding="utf-8").splitlines())
        if not records:
            ap.error(f"--redraw: no ordering_run lines in {args.redraw}")
        first = records[0]
        report(records, args.out, args.table, f"preset {first['preset']}, {first['robot']}, "
               f"{len({r['seed'] for r in records})} seeds, {first['checkpoints'][-1]:g} s runs "
               f"(redrawn from {args.redraw.name})")
        return 0
    if args.checkpoints is None:
        args.checkpoints = ",".join(f"{c:g}" for c in CHECKPOINTS if c <= args.time)
    marks = _floats(args.checkpoints)
    if args.seeds < 1 or args.time <= 0 or not marks or marks[0] <= 0 or marks[-1] > args.time:
        ap.error(f"need --seeds >= 1, --time > 0 and checkpoints in (0, --time]; got --seeds {args.seeds}, "
                 f"--time {args.time:g}, --checkpoints {args.checkpoints!r}")
    if marks[-1] < args.time:
        marks.append(args.time)
    scenes = [s for s in args.scenes.split(",") if s]
    try:
        _check_problems(scenes, args.robot)
    except Exception as e:  # noqa: BLE001 - the typed error's one line, before any run
        ap.error(str(e))
    todo = tasks(args.preset, scenes, args.seeds, args.robot, marks)
    order = {(t["scene"], t["seed"], t["planner"]): i for i, t in enumerate(todo)}
    # Workers finish out of order; the summary follows the runs' order (and --scenes).
    records = sorted(run_all(todo, args.jobs, args.warmup), key=lambda r: order[(r["scene"], r["seed"], r["planner"])])
    header = f"preset {args.preset}, {args.robot}, {args.seeds} seeds, {args.time:g} s runs, --jobs {args.jobs}"
    report(records, args.out, args.table, header)
    return 0


if __name__ == "__main__":
    sys.exit(main())
