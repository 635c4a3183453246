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
@given(st.integers(2, 3), st.integers(1, 12), st.integers(0, 2**32 - 1))
def test_dense_qp_matches_quadprog(n: int, m: int, seed: int) -> None:
    """min |z - z0|^2 s.t. C z <= d: the same minimiser as quadprog (to 1e-9), or both call it infeasible."""
    rng = np.random.default_rng(seed)
    z0 = rng.normal(scale=2.0, size=n)
    C = rng.normal(size=(m, n))
    d = rng.normal(size=m)
    status, z = _core.nearest_point(z0, C, d)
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
    status, _ = _core.nearest_point(np.zeros(2), np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-1.0, -1.0]))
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
