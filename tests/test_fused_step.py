"""The fused first-order loop (cbf_ompl.fused_step) is bit-identical to the generic kernel loop.

``ScalarKernel.fused`` switches between the two; over random scenes, robot
parameters, steering settings, starts (some a hair outside an obstacle) and
targets (some inside obstacles), both must return exactly the same states,
inputs, durations, statuses, step counts, arc lengths and QP counts
(``np.array_equal``, no tolerance).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from first_order_problems import assert_identical, check_exact, check_exploratory, paper_pairs, problems
from hypothesis import given, settings

from cbf_ompl import ExactSteering, ExploratorySteering, SteerStatus, fused_step, load_scene, scalar_kernel
from cbf_ompl.fused_step import fused_model
from cbf_ompl.robots import DoubleIntegrator, Robot, SingleIntegrator, Unicycle
from cbf_ompl.steering import SteeringResult


def _both(steer: ExploratorySteering, call: Any) -> tuple[SteeringResult, SteeringResult]:
    """``call()`` on the fused and on the generic loop of ``steer``'s kernel."""
    kernel = steer.kernel
    assert kernel is not None and kernel._fused_model is not None
    # The Python fused loop; tests/test_compiled_step.py compares the compiled one with it.
    kernel.compiled = False
    kernel.fused = True
    fused = call()
    kernel.fused = False
    generic = call()
    kernel.fused = kernel.compiled = True
    return fused, generic


@settings(max_examples=60)
@given(pb=problems())
def test_fused_exploratory_steering_is_bit_identical(pb: dict[str, Any]) -> None:
    check_exploratory(pb, _both)


@settings(max_examples=60)
@given(pb=problems())
def test_fused_exact_steering_is_bit_identical(pb: dict[str, Any]) -> None:
    check_exact(pb, _both)


@pytest.mark.parametrize("kind", ["exploratory", "exact"])
@pytest.mark.parametrize("robot", [Unicycle(), SingleIntegrator()], ids=["unicycle", "single-integrator"])
def test_fused_loop_on_the_paper_scene(kind: str, robot: Robot) -> None:
    """300 fixed pairs of planner-sized steering calls; every status the loop can end with shows up."""
    scene = load_scene("paper")
    n = 300
    starts, targets = paper_pairs(robot, n, 5)
    if kind == "exploratory":
        steer: ExploratorySteering = ExploratorySteering(robot, scene.barriers(), max_steps=40)
    else:
        steer = ExactSteering(robot, scene.barriers(), max_steps=100, tolerance=0.1, clf_rate=2.0)
    statuses = set()
    qps = 0
    for i in range(n):
        s, t = starts[i : i + 1], targets[i : i + 1]
        fused, generic = _both(steer, lambda: steer.steer(s, t))
        assert_identical(fused, generic)
        statuses.add(int(fused.status[0]))
        qps += int(fused.qp_solves[0])
    assert qps > 0
    expected = {SteerStatus.COMPLETED} if kind == "exploratory" else {SteerStatus.REACHED}
    assert expected <= statuses


def test_fused_model_only_for_the_exact_first_order_classes() -> None:
    class Tuned(Unicycle):
        """A subclass could override a scalar method the fused loop inlines."""

    assert fused_model(Unicycle()) == "unicycle"
    assert fused_model(SingleIntegrator()) == "single-integrator"
    assert fused_model(Tuned()) is None
    assert fused_model(DoubleIntegrator()) is None
    kernel = ExactSteering(DoubleIntegrator(), load_scene("paper").barriers()).kernel
    assert kernel is not None and kernel._fused_model is None
    # The gate's choice of test uses the same slack on both loops.
    assert fused_step._LOWER_BOUND_SLACK == scalar_kernel._LOWER_BOUND_SLACK
    assert fused_step._PRETEST_BOUND == scalar_kernel._PRETEST_BOUND


@pytest.mark.parametrize("kind", ["exploratory", "exact"])
@pytest.mark.parametrize("polls", [1, 4, 30])
def test_fused_loop_stops_where_the_generic_loop_does(kind: str, polls: int) -> None:
    """The stop condition is polled before every step on both loops (INTERRUPTED after ``polls - 1`` steps)."""
    scene = load_scene("paper")
    robot = Unicycle()
    steer = (ExploratorySteering if kind == "exploratory" else ExactSteering)(robot, scene.barriers())
    start, target = np.array([[1.2, 2.55, 0.0]]), np.array([[4.0, 3.5, 1.0]])

    def run() -> SteeringResult:
        count = {"n": 0}

        def stop() -> bool:
            count["n"] += 1
            return count["n"] >= polls

        return steer.steer(start, target, stop)

    fused, generic = _both(steer, run)
    assert_identical(fused, generic)
    assert int(fused.status[0]) == SteerStatus.INTERRUPTED
    assert fused.num_states[0] == polls
