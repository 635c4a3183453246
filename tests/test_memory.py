"""A planner run gives its heap back: resident memory after plan_once is about what it was before (issue 22).

A soak worker grew 72 MB over 5,000 runs: not a leak but glibc keeping
freed heap pages of the largest runs (see :mod:`cbf_ompl.app.memory`).
Measured in a fresh interpreter so that the heap state of other tests does not
decide it; a large tree (25,044 vertices) left 7.2 MB of retained pages
without the trim (seen failing: 72.7 -> 79.9 MB).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

SCRIPT = r"""
import gc, json, psutil
from ompl import util as ou
ou.setLogLevel(ou.LOG_NONE)
from cbf_ompl import load_scene, make_robot
from cbf_ompl.app.plan import plan_once
scene, robot = load_scene("empty"), make_robot("single-integrator")
def rss():
    gc.collect()
    return psutil.Process().memory_info().rss / 2**20
plan_once(scene, robot, "cbf-rrt", 60.0, 1, with_tree=False, params={"max_iterations": 200})
before = rss()
rec = plan_once(scene, robot, "cbf-rrt", 60.0, 2, with_tree=False, params={"max_iterations": 20000, "min_extension": 0.0}).record
print(json.dumps({"before": before, "after": rss(), "vertices": rec["vertices"]}))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc_trim")
def test_plan_once_returns_its_heap() -> None:
    pytest.importorskip("psutil")
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    m = json.loads(out.stdout.strip().splitlines()[-1])
    assert m["vertices"] > 15000, m
    assert m["after"] - m["before"] < 3.0, m


def test_release_free_memory_is_harmless() -> None:
    from cbf_ompl.app.memory import release_free_memory

    assert release_free_memory() in (True, False)
