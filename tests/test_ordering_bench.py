"""benchmarks/ordering.py (issue 24 target 6): a tiny run's outputs, the summary's math, the slicing's facts.

The tiny run is one scene, two seeds, 0.6 s runs read at 0.2 and 0.5 s, in
this process (``--jobs 1``). No time and no ordering of the planners is
asserted: the math is checked on hand-made records.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

import ordering  # noqa: E402
import ordering_report as rep  # noqa: E402


def _lines(out: str, measure: str) -> list[dict[str, Any]]:
    return [r for r in (json.loads(x) for x in out.splitlines() if x.startswith("{")) if r["measure"] == measure]


def test_a_tiny_run_writes_records_summary_figure_and_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png, table = tmp_path / "o.png", tmp_path / "o.md"
    argv = ["--scenes", "paper", "--seeds", "2", "--time", "0.6", "--checkpoints", "0.2,0.5", "--jobs", "1",
            "--warmup", "0.05", "--out", str(png), "--table", str(table)]
    assert ordering.main(argv) == 0
    out = capsys.readouterr().out
    runs = _lines(out, "ordering_run")
    # 4 planners x 2 seeds, interleaved per seed with the order rotated.
    assert [(r["seed"], r["role"]) for r in runs[:5]] == [
        (1, "Adaptive CBF-RRT*"), (1, "CBF-RRT*"), (1, "CBF-RRT"), (1, "RRT*"), (2, "CBF-RRT*")]
    assert len(runs) == 8 and not any(r.get("error") for r in runs)
    for r in runs:
        # --time 0.6 is appended as the last checkpoint.
        assert r["checkpoints"] == [0.2, 0.5, 0.6]
        assert len(r["cost"]) == len(r["solved"]) == len(r["read_at"]) == 3
        assert all((c is not None) == s for c, s in zip(r["cost"], r["solved"]))
        # Reads happen in order and never before their checkpoint.
        assert all(t >= c for t, c in zip(r["read_at"], r["checkpoints"]))
        assert r["solves"] == 3  # one slice per checkpoint (these planners keep improving)
        # One run, continued: once solved stays solved and the best cost never rises.
        costs = [c for c in r["cost"] if c is not None]
        assert r["solved"] == sorted(r["solved"]) and costs == sorted(costs, reverse=True)
    summary = _lines(out, "ordering_summary")
    assert [(s["scene"], s["checkpoint"]) for s in summary] == [("paper", 0.2), ("paper", 0.5), ("paper", 0.6)]
    assert all(set(s["planners"]) == set(rep.ROLES) for s in summary)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = table.read_text()
    assert "### paper" in text and "| 0.5 |" in text and "Adaptive CBF-RRT*" in text
    # Redrawn from the saved lines, the summary is the same.
    saved = tmp_path / "o.jsonl"
    saved.write_text(out)
    assert ordering.main(["--redraw", str(saved), "--table", str(tmp_path / "r.md")]) == 0
    assert _lines(capsys.readouterr().out, "ordering_summary") == summary


def test_bad_checkpoints_and_scenes_are_usage_errors(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        ordering.main(["--time", "1", "--checkpoints", "0.5,2"])
    assert e.value.code == 2 and "checkpoints in (0, --time]" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        ordering.main(["--time", "0.3"])  # no default checkpoint (0.5 s first) within 0.3 s
    assert e.value.code == 2 and "--checkpoints ''" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        ordering.main(["--scenes", "no-such-scene", "--time", "1", "--checkpoints", "0.5"])
    assert e.value.code == 2 and "no-such-scene" in capsys.readouterr().err


@pytest.mark.parametrize(("df", "t"), [(1, 12.7062), (2, 4.3027), (4, 2.7764), (9, 2.2622), (19, 2.0930), (60, 2.0003)])
def test_t_quantile_is_the_tables(df: int, t: float) -> None:
    assert rep.t_quantile(df) == pytest.approx(t, abs=1e-4)


def test_mean_interval_is_the_student_t_interval() -> None:
    values = [10.0, 12.0, 11.0, 13.0, 9.0]  # mean 11, s = sqrt(2.5)
    got = rep.mean_interval(values)
    half = 2.7764451 * math.sqrt(2.5) / math.sqrt(5)
    assert got["n"] == 5 and got["mean"] == pytest.approx(11.0)
    assert (got["lo"], got["hi"]) == (pytest.approx(11.0 - half, abs=1e-6), pytest.approx(11.0 + half, abs=1e-6))
    assert rep.mean_interval([4.0]) == {"n": 1, "mean": 4.0, "lo": None, "hi": None}
    assert rep.mean_interval([])["mean"] is None


def _rec(role: str, seed: int, costs: list[float | None]) -> dict[str, Any]:
    return {"measure": "ordering_run", "role": role, "scene": "s", "seed": seed, "checkpoints": [1.0, 2.0],
            "cost": costs, "solved": [c is not None for c in costs], "read_at": [1.0, 2.0]}


def _records(
    adaptive: list[float], star: list[float], rrt: list[float | None], ref: list[float]
) -> list[dict[str, Any]]:
    out = []
    for role, costs in zip(rep.ROLES, (adaptive, star, rrt, ref)):
        out += [_rec(role, seed, [None, c]) if seed == 1 else _rec(role, seed, [c, c])
                for seed, c in enumerate(costs, start=1)]
    return out


def test_summary_uses_the_seeds_every_cbf_planner_solved() -> None:
    # CBF-RRT misses seed 3 at 2 s; every planner misses seed 1 at 1 s.
    recs = _records([10.0, 11.0, 1.0, 12.0], [23.0, 24.0, 2.0, 25.0], [33.0, 34.0, None, 35.0], [5.0, 6.0, 7.0, 8.0])
    at1, at2 = rep.summarise(recs)
    assert (at1["checkpoint"], at1["common_seeds"], at2["common_seeds"]) == (1.0, 2, 3)
    p = at2["planners"]
    # Seed 3 (Adaptive's cheapest) is left out for all: the means are over seeds 1, 2 and 4.
    assert p["Adaptive CBF-RRT*"]["mean"] == pytest.approx(11.0)
    assert p["CBF-RRT*"]["mean"] == pytest.approx(24.0)
    assert p["RRT*"]["mean"] == pytest.approx((5.0 + 6.0 + 8.0) / 3)
    assert (p["CBF-RRT"]["solved"], p["CBF-RRT"]["runs"], p["Adaptive CBF-RRT*"]["solved"]) == (3, 4, 4)
    assert at1["planners"]["CBF-RRT"]["solved"] == 2
    half = 4.3026527 * 1.0 / math.sqrt(3)  # s = 1 for 10, 11, 12
    assert p["Adaptive CBF-RRT*"]["hi"] == pytest.approx(11.0 + half, abs=1e-6)
    assert at2["order"] == ["Adaptive CBF-RRT*", "CBF-RRT*", "CBF-RRT"]
    assert at2["adaptive_lowest"] is True
    # 11 + 2.48 < 24 - 2.48 and < 34 - 2.48: the intervals separate.
    assert at2["separated"] is True


def test_lowest_and_separated_decisions() -> None:
    # Adaptive lowest in mean, but its interval overlaps CBF-RRT*'s.
    recs = _records([10.0, 14.0, 12.0], [11.0, 15.0, 13.0], [20.0, 21.0, 22.0], [1.0, 1.0, 1.0])
    cell = rep.summarise(recs)[1]
    assert cell["adaptive_lowest"] is True and cell["separated"] is False
    # Adaptive's mean (12) is below CBF-RRT*'s lower bound (18 - 2.48), its upper bound (12 + 4.97) is not.
    recs = _records([10.0, 12.0, 14.0], [17.0, 18.0, 19.0], [30.0, 31.0, 32.0], [1.0, 1.0, 1.0])
    cell = rep.summarise(recs)[1]
    assert cell["adaptive_lowest"] is True and cell["separated"] is False
    # CBF-RRT* lowest: Adaptive not lowest, the reference line plays no part.
    recs = _records([12.0, 13.0, 14.0], [10.0, 11.0, 12.0], [20.0, 21.0, 22.0], [1.0, 1.0, 1.0])
    cell = rep.summarise(recs)[1]
    assert cell["adaptive_lowest"] is False and cell["separated"] is False
    assert cell["order"] == ["CBF-RRT*", "Adaptive CBF-RRT*", "CBF-RRT"]
    # No seed solved by all at 1 s (seed 1 unsolved, one seed only): no decision.
    recs = _records([10.0], [11.0], [12.0], [1.0])
    cell = rep.summarise(recs)[0]
    assert cell["common_seeds"] == 0 and cell["adaptive_lowest"] is None and cell["separated"] is None


@pytest.mark.parametrize("name", ["rrtstar", "cbf-rrtstar"])
def test_sliced_solves_continue_one_tree_and_rrtstar_reports_at_the_end(name: str) -> None:
    """The facts the slicing rests on (DEVELOPERS.md): a second ``ss.solve`` grows the same tree,
    and og.RRTstar hands its solution to the problem definition only when its solve ends."""
    import time

    from ompl import base as ob

    from cbf_ompl.app.planners import build
    from cbf_ompl.geometry.builtin_scenes import load_scene
    from cbf_ompl.robots import robot_for_scene

    scene = load_scene("paper")
    ss, p = build(name, scene, robot_for_scene("unicycle", scene), seed=3)
    ss.setup()
    pdef = ss.getProblemDefinition()
    best_in_pdef_during: list[bool] = []

    def vertices() -> int:
        if name != "rrtstar":
            return int(p.statistics()["vertices"])
        data = ob.PlannerData(ss.getSpaceInformation())
        ss.getPlannerData(data)
        return int(data.numVertices())

    def poll() -> bool:
        best = p.bestCost().value() if name == "rrtstar" else p.best_cost
        if math.isfinite(best):
            best_in_pdef_during.append(bool(pdef.hasExactSolution()))
        return False

    end = time.perf_counter() + 0.5
    ss.solve(ob.PlannerTerminationCondition(lambda: poll() or time.perf_counter() >= end))
    assert best_in_pdef_during, "no solution within 0.5 s"
    assert pdef.hasExactSolution()
    if name == "rrtstar":
        assert not any(best_in_pdef_during)  # found during the solve, in the pdef only after it
    else:
        assert any(best_in_pdef_during)  # ours reports during its solve
    first = vertices()
    ss.solve(0.3)
    assert vertices() > first


def test_t_quantile_matches_scipy_where_installed() -> None:
    stats = pytest.importorskip("scipy.stats")
    for df in range(1, 41):
        assert rep.t_quantile(df) == pytest.approx(float(stats.t.ppf(0.975, df)), rel=1e-9)


def test_a_planner_that_stops_at_its_first_solution_keeps_its_cost() -> None:
    # og.RRT (not optimizing in the registry) returns at its first exact solution, long before 0.5 s.
    task = {"planner": "rrt", "role": "RRT", "preset": "default", "scene": "paper", "robot": "unicycle", "seed": 2,
            "checkpoints": [0.5, 1.0]}
    rec = ordering.measure(task)
    assert rec["solved"] == [True, True] and rec["cost"][0] == rec["cost"][1]
    # Not called again: one solve, and the second read follows the first at once.
    assert rec["solves"] == 1 and rec["read_at"][1] < 0.5


@pytest.mark.parametrize("name", ["rrtstar", "cbf-rrtstar", "adaptive-cbf-rrtstar", "cbf-rrt"])
def test_slicing_a_run_does_not_change_what_it_grows(name: str) -> None:
    """Bounded by iterations (not time), one solve and five continued ones grow the same tree, the same cost."""
    from ompl import base as ob

    from cbf_ompl.app.planners import build
    from cbf_ompl.geometry.builtin_scenes import load_scene
    from cbf_ompl.robots import robot_for_scene

    scene = load_scene("paper")
    robot = robot_for_scene("unicycle", scene)

    def evaluations(n: int) -> Any:
        # og.RRTstar evaluates its condition once per iteration: n evaluations, n iterations.
        count = [0]

        def done() -> bool:
            count[0] += 1
            return count[0] > n

        return ob.PlannerTerminationCondition(done)

    def grown(slices: int) -> tuple[int, float]:
        ss, p = build(name, scene, robot, seed=3, params=None if name == "rrtstar" else {"max_iterations": 1500})
        ss.setup()
        for k in range(slices):
            if name == "rrtstar":
                ss.solve(evaluations(3000 // slices))
            else:
                p.set_param("max_iterations", 1500 * (k + 1) // slices)  # the iterations so far, in total
                ss.solve(100.0)
        if name == "rrtstar":
            data = ob.PlannerData(ss.getSpaceInformation())
            ss.getPlannerData(data)
            vertices = int(data.numVertices())
        else:
            vertices = int(p.statistics()["vertices"])
        assert ss.getProblemDefinition().hasExactSolution()
        return vertices, float(ss.getSolutionPath().cost(ss.getOptimizationObjective()).value())

    assert grown(5) == grown(1)
