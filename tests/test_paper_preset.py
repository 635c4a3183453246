"""The ``paper`` preset, Algorithm 2 as printed, and the exact CLF-CBF-QP baseline planner."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from ompl import tools as ot

import cbf_ompl
from cbf_ompl.app import cli
from cbf_ompl.app.benchmark import run_benchmark
from cbf_ompl.exceptions import ParameterError
from cbf_ompl.planning.exact_planner import ExactCLFCBFQP
from cbf_ompl.planning.planner import CBFRRTstar
from cbf_ompl.planning.cross_entropy_estimator import CrossEntropyEstimator
from cbf_ompl.planning.density import CrossEntropyDensity
from cbf_ompl.planning.kl import grid_kl
from cbf_ompl.app.planners import build, get_spec
from cbf_ompl.planning.presets import PAPER_DEVIATIONS, PRESETS, paper_clf_robot
from cbf_ompl.ompl_edge.setups import make_geometric_setup, seed_ompl

PAPER_VARIANTS = ("cbf-rrt-paper", "cbf-rrtstar-paper", "adaptive-cbf-rrtstar-paper")


def _planner(scene: str = "paper", **kw: object) -> tuple[object, CBFRRTstar]:
    sc = cbf_ompl.load_scene(scene)
    robot = cbf_ompl.make_robot("unicycle")
    ss = make_geometric_setup(sc, robot)
    p = CBFRRTstar(ss.getSpaceInformation(), sc, robot, **kw)
    ss.setPlanner(p)
    return ss, p


# ---------------------------------------------------------------- the preset
def test_preset_sets_every_paper_value_and_defaults_are_the_listed_ones() -> None:
    _, paper = _planner(adaptive=True, preset="paper")
    _, default = _planner(adaptive=True)
    assert {d.parameter for d in PAPER_DEVIATIONS} == set(PRESETS["paper"])
    for d in PAPER_DEVIATIONS:
        assert paper.get_param(d.parameter) == d.paper, d.parameter
        if d.robot is None:
            assert default.get_param(d.parameter) == d.default, d.parameter
            assert CBFRRTstar.PARAMS[d.parameter].default == d.default, d.parameter
        else:
            # One robot's default (Robot.default_gains); the others keep the paper's.
            sc = cbf_ompl.load_scene("paper")
            robot = cbf_ompl.make_robot(d.robot)
            si = make_geometric_setup(sc, robot).getSpaceInformation()
            assert CBFRRTstar(si, sc, robot).get_param(d.parameter) == d.default, d.parameter
            assert CBFRRTstar(si, sc, robot, preset="paper").get_param(d.parameter) == d.paper, d.parameter
            assert default.get_param(d.parameter) == d.paper == CBFRRTstar.PARAMS[d.parameter].default, d.parameter
        assert d.paper != d.default, d.parameter
    assert paper.preset == "paper" and default.preset is None
    # Values the paper shares with the defaults stay as they are.
    assert paper.get_param("exact_reference") == "zero" and paper.get_param("alpha1") == 1.0
    assert paper.get_param("path_shortcut") is False


def test_every_deviation_is_in_the_developers_table() -> None:
    text = (Path(__file__).parents[1] / "DEVELOPERS.md").read_text(encoding="utf-8")
    table = text[text.index("## Defaults that differ from the paper"):]
    for d in PAPER_DEVIATIONS:
        assert f"`{d.parameter}`" in table, d.parameter


def test_explicit_parameters_override_the_preset_and_bad_presets_are_refused() -> None:
    _, p = _planner(preset="paper", clf_rate=3.0)
    assert p.get_param("clf_rate") == 3.0 and p.get_param("slack_weight") == 1.0
    with pytest.raises(ParameterError, match="preset"):
        _planner(preset="papers")


def test_slack_weight_clf_and_stall_reach_the_exact_steering() -> None:
    ss, p = _planner(slack_weight=7.0)
    p.setup()
    assert p._exact.filter.slack_weight == 7.0 and p._exact.robot.clf_mode == "lookahead"
    p.set_param("slack_weight", 1.0)
    p.set_param("clf", "paper")
    p.set_param("exact_connect_on_stall", False)
    p.setup()
    assert p._exact.filter.slack_weight == 1.0
    assert p._exact.robot.clf_mode == "paper" and p.robot.clf_mode == "lookahead"
    assert p._exact.connect_on_stall is False
    with pytest.raises(ParameterError, match="slack_weight"):
        p.set_param("slack_weight", 0.0)


def test_paper_clf_robot_copies_only_the_unicycle() -> None:
    uni = cbf_ompl.make_robot("unicycle", v_max=0.7)
    copy = paper_clf_robot(uni)
    assert copy is not uni and copy.clf_mode == "paper" and copy.v_max == 0.7
    si = cbf_ompl.make_robot("single-integrator")
    assert paper_clf_robot(si) is si


def test_non_adaptive_paper_variants_do_not_extend_to_the_goal() -> None:
    ss, p = _planner(scene="empty", preset="paper", max_iterations=150)
    seed_ompl(2)
    ss.solve(60.0)
    assert p.num_goal_trajectories == 0 and not p.tree_goal_mask().any()
    # A solution is a tree vertex in the goal disc (goal_any_vertex), which stays extendable.
    if p.first_solution_vertices is not None:
        assert math.isfinite(p.best_cost)
        sc = p.scene
        g = p._tree.goal_indices()
        assert sc.goal_contains(p.tree_states()[g, :2]).all()


def test_adaptive_paper_variant_records_the_cem_run() -> None:
    # The empty scene: extToGoal succeeds from almost every vertex, so |G| grows fast.
    ss, p = _planner(scene="empty", adaptive=True, preset="paper", sampler_n_v=3, max_iterations=120)
    seed_ompl(1)
    ss.solve(120.0)
    st = p.statistics()
    assert st["goal_trajectories"] >= 9
    hist = st["sampler_kl_history"]
    assert len(hist) == st["sampler_adaptations"] >= 2
    # The authors' grid measure uses unnormalised density values, so it can dip just below 0.
    assert hist[0] is None and all(k is not None and math.isfinite(k) for k in hist[1:])
    # The planner's own sampler runs in the core (NativeCrossEntropy), with the preset's reading and divergence.
    assert p.sampler.mode == "paper" and p.sampler.kl_method == "grid" and p.sampler.freeze is True
    if st["sampler_converged"]:
        assert st["density_converged_vertices"] is not None and hist[-1] < 0.1
        assert st["sampler_kl"] == hist[-1]
    else:
        assert st["density_converged_vertices"] is None


# ---------------------------------------------------------------- Algorithm 2 as printed
def _estimator(**kw: object) -> CrossEntropyEstimator:
    rng = np.random.default_rng(0)
    return CrossEntropyEstimator(np.array([0.0, 0.0]), np.array([10.0, 10.0]), (), rng, mode="paper", **kw)


def _traj(y: float) -> np.ndarray:
    return np.column_stack([np.linspace(0.0, 10.0, 30), np.full(30, y)])


def test_paper_mode_samples_the_density_only_when_g_is_a_multiple_of_n_v() -> None:
    est = _estimator(n_v=2, density_probability=0.5, kl_method="grid", bandwidth=0.85)
    assert not est.sample(200)[1].any()  # G empty: uniform
    est.add(_traj(5.0), 10.0)
    assert est.estimate is None and not est.sample(200)[1].any()  # |G| = 1, not a multiple
    est.add(_traj(5.2), 10.5)
    _, use = est.sample(400)  # |G| = 2: re-estimate, then u <= 0.5 draws from it
    assert est.adaptations == 1 and 120 < use.sum() < 280
    est.sample(400)
    assert est.adaptations == 1  # the same G: no second estimate (it would give KL = 0)
    est.add(_traj(5.1), 10.2)
    assert not est.sample(200)[1].any()  # |G| = 3
    est.add(_traj(5.3), 10.1)
    est.sample(50)
    assert est.adaptations == 2 and est.history[-1].kl is not None


def test_paper_mode_freezes_and_keeps_the_u_test_after_the_stop() -> None:
    est = _estimator(n_v=1, density_probability=0.5, kl_method="grid", kl_threshold=1e9)
    est.add(_traj(5.0), 10.0)
    est.sample(50)
    est.add(_traj(5.0), 10.0)
    est.sample(50)
    assert est.converged and est.freeze
    frozen = est.estimate
    est.add(_traj(1.0), 5.0)
    _, use = est.sample(1000)
    assert est.estimate is frozen and est.adaptations == 2
    assert 400 < use.sum() < 600  # the frozen density under the same u <= 0.5 test


def test_grid_kl_is_zero_for_equal_estimates_and_grows_with_the_shift() -> None:
    lo, hi = np.array([0.0, 0.0]), np.array([10.0, 10.0])
    a = CrossEntropyDensity([[5.0, 5.0]], [1.0], [0.85, 0.85])
    near = CrossEntropyDensity([[5.3, 5.0]], [1.0], [0.85, 0.85])
    far = CrossEntropyDensity([[7.0, 5.0]], [1.0], [0.85, 0.85])
    assert grid_kl(a, a, lo, hi, 40) == 0.0
    assert 0.0 < grid_kl(a, near, lo, hi, 40) < grid_kl(a, far, lo, hi, 40)
    # A yaw component is marginalised out: the same positions give the same divergence.
    a3 = CrossEntropyDensity([[5.0, 5.0, 0.0]], [1.0], [0.85] * 3, (2,))
    far3 = CrossEntropyDensity([[7.0, 5.0, 2.0]], [1.0], [0.85] * 3, (2,))
    assert math.isclose(grid_kl(a3, far3, lo, hi, 40), grid_kl(a, far, lo, hi, 40), rel_tol=1e-12)


# ---------------------------------------------------------------- plan, bench, Benchmark
@pytest.mark.parametrize("name", PAPER_VARIANTS)
def test_paper_variants_run_in_plan(tmp_path: Path, name: str) -> None:
    out = tmp_path / "r.json"
    argv = ["plan", "paper", "--robot", "unicycle", "--planner", name, "--time", "0.5", "--json", str(out)]
    assert cli.main(argv) == 0
    rec = json.loads(out.read_text())
    assert rec["planner"] == name and rec["status"] in ("Exact solution", "Approximate solution")
    assert rec["path"] and rec["unsafe_states"] == 0 and rec["unsafe_segments"] == 0
    assert get_spec(name).make_planner is not None


def test_paper_variants_and_exact_planner_run_in_bench(tmp_path: Path) -> None:
    planners = [*PAPER_VARIANTS, "exact-clf-cbf-qp"]
    summary = run_benchmark(["paper"], "unicycle", planners, 1, 0.5, tmp_path, plots=False, progress_bar=False)
    assert set(summary["runs"]) == {f"geometric_{get_spec(n).label}" for n in planners}
    assert all(v == 1 for v in summary["runs"].values())


def test_paper_variants_run_in_ompl_benchmark() -> None:
    scene = cbf_ompl.load_scene("paper")
    robot = cbf_ompl.make_robot("unicycle")
    ss = make_geometric_setup(scene, robot)
    bench = ot.Benchmark(ss, "paper-preset")
    for name in [*PAPER_VARIANTS, "exact-clf-cbf-qp"]:
        bench.addPlannerAllocator(lambda si, n=name: get_spec(n).make_planner(si, scene, robot))
    req = ot.Request(maxTime=0.4, maxMem=4096.0, runCount=1, displayProgress=False, saveConsoleOutput=False)
    bench.benchmark(req)
    exp = bench.getRecordedExperimentData()
    assert len(exp.planners) == 4
    for pl in exp.planners:
        assert len(pl.runs) == 1
        status = str(pl.runs[0].to_dict().get("status ENUM"))
        assert status != "7", pl.name  # 7: CRASH


# ---------------------------------------------------------------- the exact planner
def test_exact_planner_reaches_the_goal_in_empty() -> None:
    seed_ompl(1)
    ss, p = build("exact-clf-cbf-qp", cbf_ompl.load_scene("empty"), cbf_ompl.make_robot("unicycle"))
    assert isinstance(p, ExactCLFCBFQP)
    ss.solve(10.0)
    assert ss.haveExactSolutionPath()
    states = p.solution_states()
    scene = p.scene
    assert scene.goal_contains(states[-1:, :2]).all() and not scene.goal_contains(states[:-1, :2]).any()
    st = p.statistics()
    assert st["first_solution_vertices"] == 2 and math.isfinite(st["best_cost"]) and st["qp_solves"] >= 0
    report = cbf_ompl.app.verify.verify_path(states, scene, p.robot)
    assert report.unsafe_states == 0 and report.unsafe_segments == 0


def test_exact_planner_reports_failure_in_bugtrap() -> None:
    seed_ompl(1)
    ss, p = build("exact-clf-cbf-qp", cbf_ompl.load_scene("bugtrap"), cbf_ompl.make_robot("unicycle"))
    status = ss.solve(10.0)
    assert "Approximate" in str(status) and not ss.haveExactSolutionPath()
    st = p.statistics()
    assert st["first_solution_time"] is None and math.isinf(st["best_cost"])
    assert st["steer_status"] in ("STALLED", "BUDGET_EXHAUSTED", "UNSAFE_STEP", "INFEASIBLE")
    assert not p.scene.goal_contains(p.solution_states()[:, :2]).any()


def test_exact_planner_parameters_are_validated() -> None:
    scene, robot = cbf_ompl.load_scene("empty"), cbf_ompl.make_robot("unicycle")
    si = make_geometric_setup(scene, robot).getSpaceInformation()
    with pytest.raises(ParameterError, match="clf_rate"):
        ExactCLFCBFQP(si, scene, robot, clf_rate=-1.0)
    with pytest.raises(ParameterError, match="unknown"):
        ExactCLFCBFQP(si, scene, robot, bogus=1)


def test_every_test_the_docs_name_exists() -> None:
    root = Path(__file__).parents[1]
    import re

    for doc in ("README.md", "DEVELOPERS.md"):
        text = (root / doc).read_text(encoding="utf-8")
        for path, name in re.findall(r"(tests/\w+\.py)::(\w+)", text):
            source = (root / path).read_text(encoding="utf-8")
            assert re.search(rf"def {name}\b", source), f"{doc} names {path}::{name}, which does not exist"


def test_exact_planner_turns_an_exception_into_crash(monkeypatch: pytest.MonkeyPatch) -> None:
    seed_ompl(1)
    ss, p = build("exact-clf-cbf-qp", cbf_ompl.load_scene("empty"), cbf_ompl.make_robot("unicycle"))

    def boom(q0: np.ndarray) -> np.ndarray:
        raise RuntimeError("boom")

    monkeypatch.setattr(p, "_goal_target", boom)
    status = ss.solve(1.0)
    assert "crash" in str(status).lower() and not ss.haveSolutionPath()
