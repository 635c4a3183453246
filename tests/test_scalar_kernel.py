"""The plain-float kernel and the numpy lockstep path compute the same steering.

Single-pair steering calls go through :mod:`cbf_ompl.scalar_kernel` by
default; ``scalar_rows=0`` forces the numpy path. Both must give the same
statuses and trajectories (to rounding) on scenes where QPs, input bounds and
the safety gate are all exercised.
"""

from __future__ import annotations

import numpy as np
import pytest

from cbf_ompl import ExactSteering, ExploratorySteering, SteerStatus, compiled_step, load_scene, make_robot
from cbf_ompl.barriers import BarrierSet, EllipseBarrier
from cbf_ompl.scalar_kernel import ScalarKernel
from steering_pairs import free_pairs

ROBOTS = ["single-integrator", "unicycle", "double-integrator"]


@pytest.mark.usefixtures("libm_transcendentals")  # kernel vs numpy path: the same sin on any CPU
@pytest.mark.parametrize("robot_name", ROBOTS)
@pytest.mark.parametrize("kind", ["exploratory", "exact"])
@pytest.mark.parametrize("scene_name", ["paper", "clutter"])
def test_scalar_kernel_matches_numpy_path(scene_name: str, kind: str, robot_name: str) -> None:
    scene = load_scene(scene_name)
    robot = make_robot(robot_name)
    starts, targets = free_pairs(scene_name, robot_name, 25, seed=7)
    cls = ExploratorySteering if kind == "exploratory" else ExactSteering
    extra = {} if kind == "exploratory" else {"clf_rate": 2.0, "max_steps": 100}
    fast = cls(robot, scene.barriers(), scalar_rows=1, **extra)
    slow = cls(robot, scene.barriers(), scalar_rows=0, **extra)
    assert fast.kernel is not None
    # Same QP solver on both paths: the closed-form box optimum agrees with
    # DAQP only to rounding, which turning on the spot amplifies (~1.4x per
    # step) in a few runs; tests/test_box_qp.py checks the box optimum itself.
    fast.kernel.box_frames = False
    statuses = set()
    qps = 0
    for i in range(len(starts)):
        a = fast.steer(starts[i : i + 1], targets[i : i + 1])
        b = slow.steer(starts[i : i + 1], targets[i : i + 1])
        assert int(a.status[0]) == int(b.status[0])
        assert a.num_states[0] == b.num_states[0]
        n = int(a.num_states[0])
        # Rounding differences grow along long trajectories (~1e-8 after 100
        # double-integrator steps), so the comparison allows 1e-6.
        np.testing.assert_allclose(a.states[0, :n], b.states[0, :n], atol=1e-6, rtol=0)
        np.testing.assert_allclose(a.inputs[0, : n - 1], b.inputs[0, : n - 1], atol=1e-5, rtol=0)
        assert a.arc_length[0] == pytest.approx(b.arc_length[0], abs=1e-6)
        assert a.min_barrier[0] == pytest.approx(b.min_barrier[0], abs=1e-6)
        statuses.add(int(a.status[0]))
        qps += int(a.qp_solves[0])
    # The comparison is only meaningful if the QP path was exercised.
    assert qps > 0
    if kind == "exact" and scene_name == "paper":
        assert SteerStatus.REACHED in statuses


def test_kernel_used_only_when_supported() -> None:
    robot = make_robot("unicycle")
    scene = load_scene("paper")
    assert ScalarKernel.supports(robot, scene.barriers(), "daqp")
    assert not ScalarKernel.supports(robot, scene.barriers(), "proxqp")
    assert ExploratorySteering(robot, scene.barriers(), backend="proxqp").kernel is None

    class Custom(EllipseBarrier):
        """A subclass is fine; a foreign Barrier type would not be."""

    assert ScalarKernel.supports(robot, BarrierSet([Custom([[0, 0]], [[1, 1]], [0])]), "daqp")


def test_unsafe_start_takes_no_step_on_either_path() -> None:
    scene = load_scene("paper")
    robot = make_robot("single-integrator")
    inside = np.array([[9.16, 2.8]])  # centre of an obstacle
    target = np.array([[12.0, 2.8]])
    for rows in (0, 4):
        res = ExploratorySteering(robot, scene.barriers(), scalar_rows=rows).steer(inside, target)
        assert res.num_states[0] == 1
        assert int(res.status[0]) in (SteerStatus.UNSAFE_STEP, SteerStatus.INFEASIBLE)


@pytest.mark.parametrize("rows", [0, 4])
@pytest.mark.parametrize("kind", ["exploratory", "exact"])
def test_stop_condition_interrupts_both_paths(rows: int, kind: str) -> None:
    scene = load_scene("empty")
    robot = make_robot("unicycle")
    cls = ExploratorySteering if kind == "exploratory" else ExactSteering
    steer = cls(robot, scene.barriers(), scalar_rows=rows)
    polls = {"n": 0}

    def stop() -> bool:
        polls["n"] += 1
        return polls["n"] > 2

    res = steer.steer(np.array([[1.0, 1.0, 0.0]]), np.array([[4.0, 1.0, 0.0]]), stop)
    assert int(res.status[0]) == SteerStatus.INTERRUPTED
    # The Python loops poll before every step: two steps ran, the third poll
    # stopped it. The compiled loop polls every STOP_POLL_STEPS steps.
    compiled = rows > 0 and steer.kernel is not None and steer.kernel.compiled and compiled_step.available()
    steps = 2 * compiled_step.STOP_POLL_STEPS if compiled else 2
    assert res.num_states[0] == steps + 1
    assert scene.is_free(res.states[0, : steps + 1, :2]).all()


def test_cost_bounds_prune_without_changing_the_answer() -> None:
    """Rows that cannot beat their bound are PRUNED; rows that can are unchanged."""
    scene = load_scene("paper")
    robot = make_robot("unicycle")
    starts, targets = free_pairs("paper", "unicycle", 12, seed=11)
    steer = ExactSteering(robot, scene.barriers(), clf_rate=2.0, max_steps=100, scalar_rows=64)
    free = steer.steer(starts, targets)
    # Bound each row at its own unbounded cost: reached rows with arc < bound
    # must come out the same, the rest may be pruned but never REACHED cheaper.
    bounds = np.where(free.reached, free.arc_length + 1e-9, 0.5 * np.linalg.norm(targets[:, :2] - starts[:, :2], axis=1))
    pruned = steer.steer(starts, targets, cost_offsets=np.zeros(len(starts)), cost_bounds=bounds)
    for i in range(len(starts)):
        if free.reached[i]:
            assert pruned.reached[i]
            assert pruned.arc_length[i] == free.arc_length[i]
        else:
            assert not pruned.reached[i]
    # A bound below the straight-line distance prunes at once.
    assert np.all(pruned.status[~free.reached] != SteerStatus.REACHED)
    tight = steer.steer(starts[:3], targets[:3], cost_offsets=np.zeros(3), cost_bounds=np.full(3, 1e-3))
    assert np.all(tight.status == SteerStatus.PRUNED)
    # Shared bound: after the first reached row, later rows must beat it.
    same = np.repeat(targets[:1], 4, axis=0)
    near = starts[:1] + np.zeros((4, 1))
    shared = steer.steer(near, same, cost_offsets=np.zeros(4), cost_bounds=np.full(4, np.inf), shared_bound=True)
    if shared.reached[0]:
        # Identical rows cannot beat the first one's cost.
        assert not shared.reached[1:].any()


@pytest.mark.parametrize("robot_name", ["unicycle", "single-integrator"])
def test_rows_from_the_input_matrix_equal_cbf_rows_s(robot_name: str) -> None:
    """The kernel's fused row construction (ref_input_matrix_s) gives cbf_rows_s's rows."""
    robot = make_robot(robot_name)
    scene = load_scene("clutter")
    kernel = ExactSteering(robot, scene.barriers()).kernel
    assert kernel is not None
    rng = np.random.default_rng(2)
    (x0, x1), (y0, y1) = scene.bounds
    for _ in range(200):
        q = tuple(float(v) for v in [rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-3, 3)][: robot.state_dim])
        h = kernel.barrier_values(q[0], q[1])
        rows, gx, gy = kernel._rows(q, h)
        ne = len(kernel.ellipses)
        gx_all = gx[:ne] + [-n0 for n0, _, _ in kernel.planes]
        gy_all = gy[:ne] + [-n1 for _, n1, _ in kernel.planes]
        ref = robot.cbf_rows_s(q, h, gx_all, gy_all, [0.0] * len(h), kernel.alpha1, kernel.alpha2)
        ref.extend(robot.extra_rows_s(q, kernel.dt))
        np.testing.assert_allclose(np.array(rows), np.array(ref), rtol=0, atol=0)
