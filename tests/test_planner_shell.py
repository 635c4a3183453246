"""The Python shell around the core's iterations (issue 24, target 3): what it does between slices.

The core grows the tree; the shell between its slices records progress,
:math:`\\mathcal{G}` and the reports to the problem definition. These tests
pin what the shell must not spend time on (copies nobody reads) and the rule
that bounds the reports' share of a run, without timing anything.
"""

from __future__ import annotations

from typing import Any

import pytest
from ompl import util as ou

from cbf_ompl import load_scene, make_robot
from cbf_ompl.ompl_edge.setups import make_geometric_setup, seed_ompl
from cbf_ompl.planning import report_pacing
from cbf_ompl.planning.planner import CBFRRTstar
from cbf_ompl.planning.report_pacing import report_period
from cbf_ompl.planning.tree import SearchTree

ou.setLogLevel(ou.LOG_WARN)


def _solved(adaptive: bool, monkeypatch: pytest.MonkeyPatch) -> tuple[CBFRRTstar, list[int]]:
    copies: list[int] = []
    real = SearchTree.dense_states

    def counted(self: SearchTree, i: int) -> Any:
        copies.append(int(i))
        return real(self, i)

    monkeypatch.setattr(SearchTree, "dense_states", counted)
    scene, robot = load_scene("paper"), make_robot("unicycle")
    ss = make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, adaptive=adaptive, max_iterations=400)
    ss.setPlanner(planner)
    seed_ompl(3)
    ss.solve(30.0)
    return planner, copies


def test_cbf_rrtstar_copies_no_dense_path_per_goal_trajectory(monkeypatch: pytest.MonkeyPatch) -> None:
    planner, copies = _solved(False, monkeypatch)
    assert planner.num_goal_trajectories > 0
    assert copies == []
    assert all(g.num_states is None for g in planner.goal_trajectories)


def test_the_adaptive_sampler_still_gets_every_goal_trajectorys_states(monkeypatch: pytest.MonkeyPatch) -> None:
    planner, copies = _solved(True, monkeypatch)
    assert planner.num_goal_trajectories > 0
    # The core's cross-entropy sampler takes its goal leaves' paths inside the
    # core; the shell copies out only the paths the core did not hand it (the
    # shortcut walks' shortened best paths), each once.
    assert type(planner.sampler).__name__ == "NativeCrossEntropy"
    assert planner.sampler.num_goal_trajectories == planner.num_goal_trajectories
    copied = [g.vertex for g in planner.goal_trajectories if g.num_states is not None]
    assert copies == copied
    assert all(g.num_states >= 2 for g in planner.goal_trajectories if g.num_states is not None)


def test_reports_take_a_bounded_share_of_the_run() -> None:
    share, least, longest = report_pacing.REPORT_SHARE, report_pacing.REPORT_PERIOD, report_pacing.REPORT_LONGEST
    assert report_period(0.0) == least
    assert report_period(0.5 * least * share) == least
    for cost in (0.005, 0.01, 0.9 * longest * share):
        wait = report_period(cost)
        assert least <= wait <= longest and cost / (cost + wait) <= share
    # A report slower than the share allows at the longest wait: the path is never staler than that.
    assert report_period(10.0) == longest
