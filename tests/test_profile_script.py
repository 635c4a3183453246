"""benchmarks/profile_planner.py runs, and two processes with the same seed grow the same tree.

Runs the script in child processes and compares what they report. No time is asserted.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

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


def test_two_processes_report_the_same_tree() -> None:
    (first,) = _run("--no-profile")
    (second,) = _run("--no-profile")
    assert first["iterations"] == second["iterations"] == 300
    assert first["vertices"] == second["vertices"]
    # Seed 2 finds a solution within 300 iterations, so the costs compared are finite.
    assert first["best_cost"] == second["best_cost"] < float("inf")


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
