"""Issue 23 item 7: the review's clean-ups (dead code, the import layering, shared constants, validating once)."""

from __future__ import annotations

import ast
import collections
import math
import pathlib
from collections.abc import Callable
from typing import Any

import pytest
from ompl import base as ob
from ompl import geometric as og

import cbf_ompl
from cbf_ompl import CBFRRTstar, load_scene, make_geometric_setup, make_robot
from cbf_ompl.app import cli, planners
from cbf_ompl.app.metrics import PathMetrics
from cbf_ompl.geometry.barriers import STRICT_FLOOR
from cbf_ompl.geometry.scene import Scene
from cbf_ompl.native import _core
from cbf_ompl.ompl_edge import setups
from cbf_ompl.ompl_edge.simplify import TreePathPlanner
from cbf_ompl.planning import growth
from cbf_ompl.planning import planner as planner_module
from cbf_ompl.planning.adaptive_sampling import AdaptiveSampler, ArraySampler
from cbf_ompl.planning.cross_entropy import CrossEntropySampler
from cbf_ompl.planning.tree import near_radius
from cbf_ompl.qp.solution import QPSolution
from cbf_ompl.steering import cbf_qp, exact
from cbf_ompl.steering.settings import SettingsView


@pytest.mark.parametrize(
    ("owner", "name"),
    [(PathMetrics, "as_dict"), (SettingsView, "backend_name"), (QPSolution, "num_found")],
)
def test_dead_code_is_gone(owner: type, name: str) -> None:
    # Unused anywhere (package, tests, docs, benchmarks) when removed.
    assert name not in vars(owner) and not any(name in vars(base) for base in owner.__mro__)


def _setup_and_planner(adaptive: bool) -> tuple[Any, Any]:
    scene = load_scene("paper")
    robot = make_robot("single-integrator")
    setup = make_geometric_setup(scene, robot)
    return setup, CBFRRTstar(setup.getSpaceInformation(), scene, robot, adaptive=adaptive)


class _LearningOnly(ob.ValidStateSampler):
    """A user's adaptive sampler without the array fast path."""

    def sample(self, state: Any) -> bool:
        return False

    def add_goal_trajectory(self, states: Any, cost: float) -> None:
        pass


def test_sampler_protocols_are_declared() -> None:
    setup, planner = _setup_and_planner(adaptive=True)
    si = setup.getSpaceInformation()
    cem = CrossEntropySampler(si, planner.robot)
    assert isinstance(cem, AdaptiveSampler) and isinstance(cem, ArraySampler)
    user = _LearningOnly(si)
    assert isinstance(user, AdaptiveSampler) and not isinstance(user, ArraySampler)
    assert not isinstance(ob.UniformValidStateSampler(si), AdaptiveSampler)


def test_simplification_reads_planners_through_a_protocol() -> None:
    setup, planner = _setup_and_planner(adaptive=False)
    assert isinstance(planner, TreePathPlanner)
    assert not isinstance(og.RRTstar(setup.getSpaceInformation()), TreePathPlanner)


def test_shared_constants_are_the_cores() -> None:
    # One definition each, in the C++ core; Python reads them from the module.
    assert growth.COST_EPS == _core.COST_EPS and planner_module._COST_EPS == _core.COST_EPS
    assert STRICT_FLOOR == _core.STRICT_FLOOR
    assert cbf_qp._HOLD == _core.BARRIER_HOLD
    assert exact._FEAS_TOL == _core.FEAS_TOL and exact.SLOWER_CONNECTIONS == _core.SLOWER_CONNECTIONS


def test_no_python_module_repeats_a_shared_number() -> None:
    names = {"COST_EPS", "_COST_EPS", "STRICT_FLOOR", "_HOLD", "BARRIER_HOLD", "_FEAS_TOL", "SLOWER_CONNECTIONS"}
    literal = []
    for path in pathlib.Path(cbf_ompl.__file__).parent.rglob("*.py"):
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            target = getattr(node, "target", None) or (getattr(node, "targets", None) or [None])[0]
            if isinstance(target, ast.Name) and target.id in names and isinstance(node.value, ast.Constant):
                literal.append(f"{path.name}: {target.id}")
    assert not literal


def test_near_radius_is_the_cores(monkeypatch: pytest.MonkeyPatch) -> None:
    for n, d, lam, eta in [(0, 2, 6.0, 1.5), (2, 3, 6.0, 1.5), (1000, 3, 6.0, 1.5), (10**6, 4, 2.5, 9.0)]:
        assert near_radius(n, d, lam, eta) == _core.near_radius(n, d, lam, eta)
        m = max(n, 2)
        assert near_radius(n, d, lam, eta) == pytest.approx(min(lam * (math.log(m) / m) ** (1.0 / (d + 1)), eta))
    calls = []
    monkeypatch.setattr(_core, "near_radius", lambda *a: calls.append(a) or 0.25)
    assert near_radius(50, 3, 6.0, 1.5) == 0.25 and calls == [(50, 3, 6.0, 1.5)]


@pytest.fixture
def counted(monkeypatch: pytest.MonkeyPatch) -> collections.Counter[str]:
    """Counts of problem checks, setups built and CBFRRTstar planners constructed."""
    counts: collections.Counter[str] = collections.Counter()

    def counting(name: str, real: Callable[..., Any]) -> Callable[..., Any]:
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            counts[name] += 1
            return real(*args, **kwargs)

        return wrapper

    monkeypatch.setattr(Scene, "check_problem", counting("check_problem", Scene.check_problem))
    for name in ("make_geometric_setup", "make_control_setup"):
        wrapped = counting("setup", getattr(setups, name))
        monkeypatch.setattr(setups, name, wrapped)
        monkeypatch.setattr(planners, name, wrapped)
    monkeypatch.setattr(CBFRRTstar, "__init__", counting("planner", CBFRRTstar.__init__))
    return counts


def test_plan_checks_the_problem_and_builds_the_planner_once(counted: collections.Counter[str]) -> None:
    # Was: the problem checked 3 times (load_problem, the --param check's setup, plan_once's setup),
    # two setups and two planners (one thrown away after checking --param).
    argv = ["plan", "paper", "--robot", "single-integrator", "--planner", "cbf-rrtstar", "--time", "60"]
    assert cli.main([*argv, "--param", "range=1.0", "--param", "max_iterations=30", "-q"]) == 0
    assert counted == {"check_problem": 1, "setup": 1, "planner": 1}


def test_bench_checks_each_problem_once(counted: collections.Counter[str], tmp_path: pathlib.Path) -> None:
    # Was: 5 checks for one scene (load_problem, the --param check's setup, run_benchmark, each
    # worker context) and 3 setups. Now: one check; --param is checked against the planners'
    # parameter tables without any setup (app.planners' factories), so the one setup and the
    # one planner are the run's.
    argv = ["bench", "paper", "--robot", "single-integrator", "--planners", "cbf-rrtstar,rrtstar", "--runs", "1"]
    # --iterations stops only our planners: stock RRT* runs its whole --time, so that is short
    # (the counts do not depend on how a run ends).
    extra = ["--time", "0.5", "--iterations", "30", "--out", str(tmp_path / "b"), "--no-plots", "-q"]
    assert cli.main([*argv, *extra, "--param", "range=1.0"]) == 0
    assert counted == {"check_problem": 1, "setup": 1, "planner": 1}
