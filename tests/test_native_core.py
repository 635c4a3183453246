"""The native core's seams: its constants, its dense QP, and which steering goes native.

The trajectories themselves are compared with the numpy reference in
tests/test_steering.py (core against reference) and checked by the safety
contract in tests/test_steering_safety.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import quadprog
from hypothesis import given, settings
from hypothesis import strategies as st

from cbf_ompl import ExactSteering, ExploratorySteering, SteerStatus, load_scene, make_robot
from cbf_ompl.geometry.barriers import STRICT_FLOOR, BarrierSet, HalfPlaneBarrier
from cbf_ompl.geometry.shapes.ellipse import EllipseBarrier
from cbf_ompl.native import _core
from cbf_ompl.robots import Unicycle


def test_status_codes_and_floor_are_pythons() -> None:
    assert _core.STEER_STATUS == {s.name: int(s) for s in SteerStatus}
    assert _core.STRICT_FLOOR == STRICT_FLOOR


@settings(max_examples=300, deadline=None)
@given(st.integers(2, 4), st.integers(1, 12), st.integers(0, 2**32 - 1))
def test_dense_qp_matches_quadprog(n: int, m: int, seed: int) -> None:
    """min |z - z0|^2 s.t. C z <= d: the same minimiser as quadprog (to 1e-9), or both call it infeasible."""
    rng = np.random.default_rng(seed)
    z0 = rng.normal(scale=2.0, size=n)
    C = rng.normal(size=(m, n))
    d = rng.normal(size=m)
    status, z = _core._testing.nearest_point(z0, C, d)
    try:
        ref = quadprog.solve_qp(np.eye(n), z0, -C.T, -d, 0)[0]
    except ValueError:  # quadprog: "constraints are inconsistent, no solution"
        ref = None
    if ref is None:
        assert status == 1
        return
    assert status == 0
    np.testing.assert_allclose(z, ref, atol=1e-9 * (1.0 + np.abs(ref).max()))
    assert np.all(C @ z <= d + 1e-9 * (1.0 + np.abs(d)))


def test_dense_qp_reports_infeasible_instead_of_a_point() -> None:
    # z0 <= -1 and z0 >= 1 at once.
    status, _ = _core._testing.nearest_point(np.zeros(2), np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-1.0, -1.0]))
    assert status == 1


class _MyUnicycle(Unicycle):
    """A user subclass: its methods may differ, so it stays on the reference path."""


class _MyEllipse(EllipseBarrier):
    pass


@pytest.mark.parametrize("cls", [ExploratorySteering, ExactSteering])
def test_only_builtin_robots_barriers_and_daqp_go_native(cls: type) -> None:
    scene = load_scene("paper")
    barriers = scene.barriers()
    for name in ("unicycle", "single-integrator", "double-integrator"):
        assert cls(make_robot(name), barriers).core is not None
        assert cls(make_robot(name), barriers, native=False).core is None
        assert cls(make_robot(name), barriers, backend="proxqp").core is None
    assert cls(_MyUnicycle(), barriers).core is None
    mine = BarrierSet([_MyEllipse([[1.0, 1.0]], [[0.5, 0.5]], [0.0]), HalfPlaneBarrier.from_box(scene.bounds)])
    assert cls(make_robot("unicycle"), mine).core is None


def test_stop_is_polled_and_interrupts() -> None:
    robot = make_robot("single-integrator")
    steer = ExploratorySteering(robot, load_scene("empty").barriers(), max_steps=1000)
    calls = []

    def stop() -> bool:
        calls.append(1)
        return len(calls) >= 2

    res = steer.steer(np.array([[1.0, 1.0]]), np.array([[9.0, 9.0]]), stop)
    assert int(res.status[0]) == SteerStatus.INTERRUPTED
    # Polled every STOP_POLL_STEPS steps: interrupted at the second poll.
    assert int(res.num_states[0]) - 1 == _core.STOP_POLL_STEPS


def test_an_exception_in_stop_propagates() -> None:
    steer = ExactSteering(make_robot("unicycle"), load_scene("empty").barriers())

    def stop() -> bool:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        steer.steer(np.array([[1.0, 1.0, 0.0]]), np.array([[3.0, 1.0, 0.0]]), stop)


def _old_exact_loop(core, starts, targets, opts, offsets, bounds):
    """The shared-bound loop as the ``exact`` binding lambda ran it before it moved into the core
    (``Steerer::exact_batch``): one pair at a time, each REACHED pair lowering every bound to its cost."""
    bound = [float(b) for b in bounds]
    rows = []
    for i in range(len(starts)):
        one = core.exact(starts[i : i + 1], targets[i : i + 1], opts, np.zeros(1), np.array([bound[i] - offsets[i]]), False)
        rows.append(one)
        if int(one[4][0]) == SteerStatus.REACHED:
            total = float(offsets[i]) + float(one[5][0])
            bound = [min(b, total) for b in bound]
    return rows


@pytest.mark.parametrize("name", ["unicycle", "single-integrator", "double-integrator"])
def test_exact_batch_in_the_core_matches_the_old_binding_loop(name: str) -> None:
    """The shared-bound loop moved from the binding into the core: the same trajectories, bit for bit."""
    robot = make_robot(name)
    scene = load_scene("paper")
    core = ExactSteering(robot, scene.barriers()).core
    rng = np.random.default_rng(3)
    n = 12
    lo, hi = np.array(scene.bounds)[:, 0], np.array(scene.bounds)[:, 1]
    target = np.zeros(robot.state_dim)
    target[:2] = [2.0, 8.0]  # free, with the circle at (5.2, 5.0) near
    starts = np.zeros((n, robot.state_dim))
    pts = target[:2] + rng.uniform(-2.5, 2.5, (8 * n, 2))
    starts[:, :2] = pts[np.asarray(scene.is_free(np.clip(pts, lo + 0.1, hi - 0.1)), dtype=bool)][:n]
    targets = np.ascontiguousarray(np.tile(target, (n, 1)))
    starts = np.ascontiguousarray(starts)
    offsets = rng.uniform(0.0, 3.0, n)
    bounds = np.full(n, np.inf)
    opts = _core.ExactOptions()
    batch = core.exact(starts, targets, opts, offsets, bounds, True)
    old = _old_exact_loop(core, starts, targets, opts, offsets, bounds)
    pruned = 0
    for i, one in enumerate(old):
        k = int(one[3][0])
        assert int(batch[3][i]) == k and int(batch[4][i]) == int(one[4][0])
        np.testing.assert_array_equal(batch[0][i, :k], one[0][0, :k])
        np.testing.assert_array_equal(batch[1][i, : k - 1], one[1][0, : k - 1])
        assert float(batch[5][i]) == float(one[5][0])
        pruned += int(one[4][0]) == SteerStatus.PRUNED
    assert pruned > 0  # the shared bound did prune later pairs: the comparison covers it
    # Without the shared bound nothing is pruned (every bound is infinite).
    free = core.exact(starts, targets, opts, offsets, bounds, False)
    assert not np.any(free[4] == SteerStatus.PRUNED)


def test_exact_options_and_planner_config_are_bound_field_by_field() -> None:
    o = _core.ExactOptions()
    assert (o.max_steps, o.tolerance, o.stall_steps, o.progress_window) == (300, 0.02, 40, 20)
    assert (o.connect, o.connect_on_stall, o.track_plan, o.filtered_connection) == (True, True, False, False)
    cfg = _core.PlannerConfig()
    cfg.exact.max_steps = 77  # a nested field edits the config's own struct
    cfg.exact.track_plan = True
    assert cfg.exact.max_steps == 77 and cfg.exact.track_plan
    cfg.exact = o
    assert cfg.exact.max_steps == 300 and not cfg.exact.track_plan
    for old in ("exact_max_steps", "exact_tolerance", "exact_track_plan"):
        assert not hasattr(cfg, old)


def test_test_hooks_live_in_the_testing_submodule() -> None:
    for name in ("kept_barriers", "cull_grid_cells", "time_explore", "nearest_point"):
        assert callable(getattr(_core._testing, name))
    for cls in (_core.SingleIntegratorSteering, _core.UnicycleSteering, _core.DoubleIntegratorSteering,
                _core.SingleIntegrator3DSteering, _core.Unicycle3DSteering, _core.DoubleIntegrator3DSteering):
        for name in ("kept_barriers", "cull_grid_cells", "time_explore"):
            assert not hasattr(cls, name)
    assert not hasattr(_core, "nearest_point")
    core = ExploratorySteering(make_robot("unicycle"), load_scene("paper").barriers()).core
    starts = np.array([[1.0, 1.0, 0.0], [2.0, 1.0, 0.5]])
    targets = np.array([[2.0, 1.5, 0.0], [3.0, 1.0, 0.0]])
    steps, wall, cpu = _core._testing.time_explore(core, starts, targets, 100)
    res = core.explore(starts, targets, 100)
    assert steps == int(res[3].sum()) - 2 and wall >= 0.0 and cpu >= 0.0
    with pytest.raises(TypeError):
        _core._testing.kept_barriers(core, (1.0, 2.0, 3.0), 1.0)  # a 2-D core takes a 2-D point


@settings(max_examples=400, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_3d_box_halfspace_closed_form_matches_the_dense_qp(seed: int) -> None:
    """The 3-input CBF-QP's closed form (box cut by one row) is the dense QP's optimum, or both find none."""
    rng = np.random.default_rng(seed)
    lo = -rng.uniform(0.0, 2.0, 3)
    hi = rng.uniform(0.0, 2.0, 3)
    zr = rng.normal(scale=2.0, size=3)
    if rng.random() < 0.2:
        zr[rng.integers(0, 3)] = 0.0
    al = rng.normal(size=3)
    if rng.random() < 0.3:
        al[rng.integers(0, 3)] = 0.0
    b = float(rng.normal())
    found, z = _core._testing.box_halfspace_projection(tuple(zr), tuple(al), b, tuple(lo), tuple(hi))
    C = np.vstack([al, np.eye(3), -np.eye(3)])
    d = np.concatenate([[b], hi, -lo])
    status, ref = _core._testing.nearest_point(zr, C, d)
    if status == 1:
        assert not found
        return
    assert status == 0 and found
    np.testing.assert_allclose(z, ref, atol=1e-9 * (1.0 + np.abs(ref).max()))
