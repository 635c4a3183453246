"""The compiled first-order loop (cbf_ompl/_first_order.c) is bit-identical to the fused Python loop.

``ScalarKernel.compiled`` switches between the two. Over random scenes,
robots, settings, starts and targets both must return exactly the same
states, inputs, durations, statuses, step counts, arc lengths and QP counts
(``np.array_equal``, no tolerance); the planner must grow the same tree.
The compiled loop's own hypot must equal :func:`math.hypot` bit for bit.

CI sets ``CBF_OMPL_REQUIRE_COMPILED=1``, so there a missing build fails
instead of skipping.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
import pytest
from first_order_problems import assert_identical, check_exact, check_exploratory, paper_pairs, problems
from hypothesis import given, settings

from cbf_ompl import CBFRRTstar, ExactSteering, ExploratorySteering, SteerStatus, compiled_step, load_scene
from cbf_ompl.robots import Robot, SingleIntegrator, Unicycle, make_robot
from cbf_ompl.setups import make_geometric_setup
from cbf_ompl.steering import SteeringResult

if os.environ.get("CBF_OMPL_REQUIRE_COMPILED", "") not in ("", "0"):

    def test_the_compiled_loop_is_built() -> None:
        assert compiled_step.available(), "cbf_ompl._first_order did not build or load"


pytestmark = pytest.mark.skipif(not compiled_step.available(), reason="cbf_ompl._first_order is not built")


def _both(steer: ExploratorySteering, call: Any) -> tuple[SteeringResult, SteeringResult]:
    """``call()`` on the compiled and on the Python fused loop of ``steer``'s kernel."""
    kernel = steer.kernel
    assert kernel is not None and kernel._fused_model is not None and kernel.fused
    kernel.compiled = True
    compiled = call()
    kernel.compiled = False
    python = call()
    kernel.compiled = True
    return compiled, python


def test_hypot_is_pythons_bit_for_bit() -> None:
    rng = np.random.default_rng(11)
    parts = []
    for scale in (1e-300, 1e-8, 1e-3, 1.0, 7.0, 1e3, 1e150):
        n = 20_000
        x = rng.normal(size=n) * scale * rng.uniform(0.0, 1.0, n) ** 3
        y = rng.normal(size=n) * scale
        parts.append((x, y))
        # Short mantissas: squares and sums that are exact, and near-ties.
        parts.append((np.round(x / scale * 64.0) / 64.0 * scale, np.round(y / scale * 64.0) / 64.0 * scale))
    x = np.concatenate([p[0] for p in parts] + [np.array([0.0, -0.0, 3.0, -3.0, 5e-324, np.inf, -np.inf, np.nan, 1.0])])
    y = np.concatenate([p[1] for p in parts] + [np.array([0.0, 2.0, 4.0, -4.0, 5e-324, 1.0, np.nan, 1.0, np.nan])])
    got = compiled_step.correctly_rounded_hypot(x, y)
    want = np.array([math.hypot(a, b) for a, b in zip(x.tolist(), y.tolist())])
    same = (got == want) | (np.isnan(got) & np.isnan(want))
    assert same.all(), (x[~same][:3], y[~same][:3], got[~same][:3], want[~same][:3])


@settings(max_examples=60)
@given(pb=problems())
def test_compiled_exploratory_steering_is_bit_identical(pb: dict[str, Any]) -> None:
    check_exploratory(pb, _both)


@settings(max_examples=60)
@given(pb=problems())
def test_compiled_exact_steering_is_bit_identical(pb: dict[str, Any]) -> None:
    check_exact(pb, _both)


@pytest.mark.parametrize("kind", ["exploratory", "exact"])
@pytest.mark.parametrize("robot", [Unicycle(), SingleIntegrator()], ids=["unicycle", "single-integrator"])
def test_compiled_loop_on_the_paper_scene(kind: str, robot: Robot, monkeypatch: pytest.MonkeyPatch) -> None:
    """300 planner-sized pairs, including steps that only DAQP (through the callback) settles."""
    scene = load_scene("paper")
    starts, targets = paper_pairs(robot, 300, 5)
    if kind == "exploratory":
        steer: ExploratorySteering = ExploratorySteering(robot, scene.barriers(), max_steps=40)
    else:
        steer = ExactSteering(robot, scene.barriers(), max_steps=100, tolerance=0.1, clf_rate=2.0)
    assert steer.kernel is not None
    from cbf_ompl import scalar_kernel

    calls = {"n": 0}
    for name in ("_qp", "_qp_clf"):
        original = getattr(scalar_kernel.ScalarKernel, name)

        def counted(self: Any, *args: Any, _original: Any = original) -> Any:
            calls["n"] += 1
            return _original(self, *args)

        monkeypatch.setattr(scalar_kernel.ScalarKernel, name, counted)
    statuses = set()
    qps = 0
    for i in range(len(starts)):
        s, t = starts[i : i + 1], targets[i : i + 1]
        compiled, python = _both(steer, lambda: steer.steer(s, t))
        assert_identical(compiled, python)
        statuses.add(int(compiled.status[0]))
        qps += int(compiled.qp_solves[0])
    assert qps > 0
    expected = {SteerStatus.COMPLETED} if kind == "exploratory" else {SteerStatus.REACHED}
    assert expected <= statuses
    if isinstance(robot, Unicycle):
        assert calls["n"] > 0  # the DAQP callback ran


@pytest.mark.parametrize("kind", ["exploratory", "exact"])
@pytest.mark.parametrize("polls", [1, 2, 3])
def test_compiled_loop_polls_stop_every_few_steps(kind: str, polls: int) -> None:
    """INTERRUPTED after (polls - 1) * STOP_POLL_STEPS steps, each through the gate."""
    scene = load_scene("paper")
    robot = Unicycle()
    cls = ExploratorySteering if kind == "exploratory" else ExactSteering
    steer = cls(robot, scene.barriers(), max_steps=200)
    start, target = np.array([[1.2, 2.55, 0.0]]), np.array([[4.0, 3.5, 1.0]])
    count = {"n": 0}

    def stop() -> bool:
        count["n"] += 1
        return count["n"] >= polls

    res = steer.steer(start, target, stop)
    assert int(res.status[0]) == SteerStatus.INTERRUPTED
    assert res.num_states[0] - 1 == (polls - 1) * compiled_step.STOP_POLL_STEPS
    assert float(res.min_barrier[0]) > 0.0
    # Up to the interruption the states are the Python loop's.
    assert steer.kernel is not None
    steer.kernel.compiled = False
    full = steer.steer(start, target)
    n = int(res.num_states[0])
    assert np.array_equal(res.states[0, :n], full.states[0, :n])


class Boom(RuntimeError):
    pass


def test_an_exception_in_stop_propagates_unchanged() -> None:
    steer = ExploratorySteering(Unicycle(), load_scene("paper").barriers())

    def stop() -> bool:
        raise Boom("from the termination condition")

    with pytest.raises(Boom, match="termination condition"):
        steer.steer(np.array([[1.2, 2.55, 0.0]]), np.array([[4.0, 3.5, 1.0]]), stop)


def test_an_exception_in_the_qp_callback_propagates_unchanged(monkeypatch: pytest.MonkeyPatch) -> None:
    from cbf_ompl import scalar_kernel

    def broken(self: Any, *args: Any) -> Any:
        raise Boom("from the QP backend")

    monkeypatch.setattr(scalar_kernel.ScalarKernel, "_qp_clf", broken)
    monkeypatch.setattr(scalar_kernel.ScalarKernel, "_qp", broken)
    robot = Unicycle()
    scene = load_scene("paper")
    steer = ExactSteering(robot, scene.barriers(), max_steps=100, tolerance=0.1, clf_rate=2.0)
    starts, targets = paper_pairs(robot, 300, 5)
    with pytest.raises(Boom, match="QP backend"):
        for i in range(len(starts)):
            steer.steer(starts[i : i + 1], targets[i : i + 1])


def test_planner_grows_the_same_tree_with_either_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    from ompl import util as ou

    def tree(compiled: bool) -> tuple[np.ndarray, float]:
        if not compiled:
            monkeypatch.setattr(compiled_step, "_LIB", None)
        scene = load_scene("paper")
        robot = make_robot("unicycle")
        ss = make_geometric_setup(scene, robot)
        planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, adaptive=True, max_iterations=250)
        ss.setPlanner(planner)
        ou.RNG.setSeed(3)
        ss.solve(60.0)
        monkeypatch.undo()
        return planner.tree_states(), planner.best_cost

    (x_c, cost_c), (x_p, cost_p) = tree(True), tree(False)
    assert np.array_equal(x_c, x_p)
    assert cost_c == cost_p or (math.isinf(cost_c) and math.isinf(cost_p))


def test_a_run_nested_in_a_callback_takes_the_python_loop() -> None:
    """A termination condition that steers in the middle of a compiled run must not reuse its buffers."""
    scene = load_scene("paper")
    steer = ExploratorySteering(Unicycle(), scene.barriers(), max_steps=200)
    start, target = np.array([[1.2, 2.55, 0.0]]), np.array([[4.0, 3.5, 1.0]])
    inner: list[SteeringResult] = []

    def stop() -> bool:
        if not inner:
            assert not compiled_step.usable()
            inner.append(steer.steer(start, target))
        return False

    outer = steer.steer(start, target, stop)
    assert steer.kernel is not None
    steer.kernel.compiled = False
    plain = steer.steer(start, target)
    assert_identical(outer, plain)
    assert_identical(inner[0], plain)
    assert compiled_step.usable()
