"""benchmarks/profile_planner.py runs, and its two loops profile the same work.

The script's comparison rests on the compiled and the Python steering loop
growing the same tree for the same seed; this runs both in child processes
(``--pure-python`` must be set before ``cbf_ompl`` is imported) and compares
what they report. No time is asserted.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from cbf_ompl import compiled_step

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "profile_planner.py"


def _run(*args: str) -> list[dict[str, object]]:
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--iterations", "300", "--seed", "2", *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    ).stdout
    return [json.loads(line) for line in out.splitlines() if line.startswith("{")]


@pytest.mark.skipif(not compiled_step.available(), reason="the compiled loop is not built")
def test_both_loops_report_the_same_tree() -> None:
    (compiled,) = _run("--no-profile")
    (python,) = _run("--no-profile", "--pure-python")
    assert compiled["compiled_loop"] is True and python["compiled_loop"] is False
    assert compiled["iterations"] == python["iterations"] == 300
    assert compiled["vertices"] == python["vertices"]
    # Seed 2 finds a solution within 300 iterations, so the costs compared are finite.
    assert compiled["best_cost"] == python["best_cost"] < float("inf")


def test_profile_lines_cover_the_whole_time() -> None:
    lines = _run("--top", "5", "--planner", "adaptive-cbf-rrtstar")
    total = [r for r in lines if r["measure"] == "profile_total"]
    modules = [r for r in lines if r["measure"] == "profile_module"]
    functions = [r for r in lines if r["measure"] == "profile_function"]
    assert len(total) == 1 and total[0]["iterations"] == 300
    assert len(functions) == 5
    assert any(str(r["module"]).startswith("cbf_ompl.") for r in modules)
    # Module shares partition the profiled time (rounded to 4 digits each).
    assert sum(float(r["share"]) for r in modules) == pytest.approx(1.0, abs=1e-3 * len(modules))


def test_bad_iteration_count_is_a_usage_error() -> None:
    res = subprocess.run(
        [sys.executable, str(SCRIPT), "--iterations", "0"], capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 2
    assert "--iterations must be at least 1, got 0" in res.stderr
