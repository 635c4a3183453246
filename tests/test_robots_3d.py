"""The robots' own layout in 2-D and 3-D: start assembly, OMPL spaces, the dimension's errors.

The dynamics contract (f, g, f_jacobian by finite differences, exact
integration, the chord-deviation bound, terminal connections) runs for both
dimensions in ``test_robots.py``; here are the parts a dimension adds:

- ``start_state(scene)`` assembles the start from the scene's keys in the
  robot's layout (position of D entries, ``start_yaw`` [deg],
  ``start_velocity`` of D entries), the 2-D legacy whole-state starts stay
  accepted in 2-D only, with the same errors and INFO line as before;
- the OMPL spaces (RealVectorStateSpace(D); the double integrator's compound
  of position and velocity; the 3-D unicycle's R^3 x SO(2)) round-trip
  states, measure the reference point's distance, interpolate and check
  bounds as documented;
- ``dim`` other than 2 and 3, and a robot of another dimension than its
  scene, are ParameterErrors naming the field.
"""

from __future__ import annotations

import logging
import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from cbf_ompl.exceptions import ParameterError, SceneError
from cbf_ompl.robots import DoubleIntegrator, Robot, SingleIntegrator, Unicycle, make_robot, robot_for_scene

NAMES = ["unicycle", "single-integrator", "double-integrator"]
CASES = [(n, d) for d in (2, 3) for n in NAMES]


def fake_scene(dim: int, start: tuple[float, ...], **keys: Any) -> SimpleNamespace:
    """The start keys of a scene (what Robot.start_state reads), without its geometry."""
    base = {"start_yaw": None, "start_velocity": None, "name": "fake"}
    base.update(keys)
    return SimpleNamespace(dim=dim, start=start, _unused_logged=set(), **base)


# --------------------------------------------------------------------------- layout


@pytest.mark.parametrize(("name", "dim"), CASES)
def test_layout_follows_dim(name: str, dim: int) -> None:
    robot = make_robot(name, dim=dim)
    assert robot.workspace_dim == dim
    n = {"unicycle": dim + 1, "single-integrator": dim, "double-integrator": 2 * dim}[name]
    assert (robot.state_dim, robot.control_dim) == (n, dim)
    q = np.arange(3.0 * n).reshape(3, n)
    np.testing.assert_array_equal(robot.position(q), q[:, :dim])
    assert robot.position(q).shape == (3, dim)


def test_instances_of_both_dimensions_coexist() -> None:
    """Per-instance layouts: building a 3-D robot leaves a 2-D one of the same class unchanged."""
    flat, high = Unicycle(), Unicycle(dim=3)
    assert (flat.state_dim, flat.control_dim, flat.angle_indices) == (3, 2, (2,))
    assert (high.state_dim, high.control_dim, high.angle_indices) == (4, 3, (3,))
    assert Unicycle.workspace_dim == 2
    assert "dim=3" in repr(high) and "dim" not in repr(flat)


def test_unicycle_3d_parameters() -> None:
    robot = make_robot("unicycle", dim=3, v_max=0.8)
    assert robot.vz_max == 0.8  # defaults to v_max
    assert list(robot.params())[-1] == "vz_max"
    again = make_robot("unicycle", dim=3, **robot.params())
    assert again.params() == robot.params()
    other = make_robot("unicycle", dim=3, vz_max=0.3)
    np.testing.assert_array_equal(other.input_low, [0.0, -3.0, -0.3])
    np.testing.assert_array_equal(other.input_high, [1.0, 3.0, 0.3])
    assert "vz_max" not in make_robot("unicycle").params()


@pytest.mark.parametrize("bad", [0, 1, 4, 2.5, "2", None, True])
@pytest.mark.parametrize("name", NAMES)
def test_bad_dim_is_a_parameter_error(name: str, bad: Any) -> None:
    with pytest.raises(ParameterError) as info:
        make_robot(name, dim=bad)
    assert info.value.field == "dim"
    assert "dim" in str(info.value) and repr(bad) in str(info.value) or str(bad) in str(info.value)
    cls = {"unicycle": Unicycle, "single-integrator": SingleIntegrator, "double-integrator": DoubleIntegrator}[name]
    with pytest.raises(ParameterError, match="dim"):
        cls(dim=bad)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("name", NAMES)
def test_robot_for_scene_takes_the_scene_dimension(name: str, dim: int) -> None:
    robot = robot_for_scene(name, fake_scene(dim, (0.0,) * dim))
    assert robot.workspace_dim == dim and robot.name == name


@pytest.mark.parametrize("name", NAMES)
def test_robot_of_another_dimension_is_refused(name: str) -> None:
    for robot_dim, scene_dim in ((2, 3), (3, 2)):
        robot = make_robot(name, dim=robot_dim)
        with pytest.raises(ParameterError) as info:
            robot.start_state(fake_scene(scene_dim, (1.0,) * scene_dim))
        assert info.value.field == "robot"
        assert f"{robot_dim}-D" in str(info.value) and f"{scene_dim}-D" in str(info.value)
        assert f"dim={scene_dim}" in str(info.value)


# --------------------------------------------------------------------------- start state


def test_start_state_in_3d() -> None:
    yaw = fake_scene(3, (1.0, 2.0, 0.5), start_yaw=90.0, start_velocity=(0.1, -0.2, 0.3))
    np.testing.assert_array_equal(make_robot("single-integrator", dim=3).start_state(yaw), [1.0, 2.0, 0.5])
    np.testing.assert_allclose(make_robot("unicycle", dim=3).start_state(yaw), [1.0, 2.0, 0.5, math.pi / 2], atol=1e-15)
    np.testing.assert_array_equal(
        make_robot("double-integrator", dim=3).start_state(yaw), [1.0, 2.0, 0.5, 0.1, -0.2, 0.3]
    )
    plain = fake_scene(3, (1.0, 2.0, 0.5))
    np.testing.assert_array_equal(make_robot("unicycle", dim=3).start_state(plain), [1.0, 2.0, 0.5, 0.0])
    np.testing.assert_array_equal(make_robot("double-integrator", dim=3).start_state(plain), [1.0, 2.0, 0.5, 0, 0, 0])


def test_start_yaw_is_wrapped_to_so2_range() -> None:
    robot = make_robot("unicycle", dim=3)
    for deg, rad in ((180.0, -math.pi), (-180.0, -math.pi), (540.0, -math.pi), (270.0, -math.pi / 2)):
        got = robot.start_state(fake_scene(3, (0.0, 0.0, 0.0), start_yaw=deg))[3]
        assert -math.pi <= got < math.pi
        assert got == pytest.approx(rad, abs=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_3d_start_of_wrong_length_is_a_scene_error(name: str) -> None:
    robot = make_robot(name, dim=3)
    for start in ((1.0, 2.0), (1.0, 2.0, 3.0, 0.5)):
        with pytest.raises(SceneError) as info:
            robot.start_state(fake_scene(3, start))
        assert info.value.field == "start" and "3-D" in str(info.value)


def test_3d_start_velocity_of_wrong_length_is_a_scene_error() -> None:
    with pytest.raises(SceneError) as info:
        make_robot("double-integrator", dim=3).start_state(fake_scene(3, (0.0, 0.0, 0.0), start_velocity=(0.1, 0.2)))
    assert info.value.field == "start_velocity"


def test_2d_start_states_unchanged() -> None:
    """The 2-D forms and the legacy whole-state starts, as Scene.start_state gave them."""
    s = fake_scene(2, (1.0, 2.0), start_yaw=90.0, start_velocity=(0.25, -0.5))
    np.testing.assert_array_equal(make_robot("single-integrator").start_state(s), [1.0, 2.0])
    np.testing.assert_allclose(make_robot("unicycle").start_state(s), [1.0, 2.0, math.pi / 2], atol=1e-15)
    np.testing.assert_array_equal(make_robot("double-integrator").start_state(s), [1.0, 2.0, 0.25, -0.5])
    whole3 = fake_scene(2, (1.0, 2.0, 0.5))
    np.testing.assert_array_equal(make_robot("unicycle").start_state(whole3), [1.0, 2.0, 0.5])
    whole4 = fake_scene(2, (1.0, 2.0, 0.5, -0.5))
    np.testing.assert_array_equal(make_robot("double-integrator").start_state(whole4), [1.0, 2.0, 0.5, -0.5])
    for name in ("single-integrator", "double-integrator"):
        with pytest.raises(SceneError, match=r"has 3 entries \(x, y, yaw\)"):
            make_robot(name).start_state(whole3)
    for name in ("single-integrator", "unicycle"):
        with pytest.raises(SceneError, match=r"has 4 entries \(x, y, vx, vy\)"):
            make_robot(name).start_state(whole4)


def test_unused_start_keys_log_one_info_line(caplog: pytest.LogCaptureFixture) -> None:
    s = fake_scene(3, (0.0, 0.0, 0.0), start_yaw=30.0, start_velocity=(0.0, 0.0, 0.1))
    robot = make_robot("single-integrator", dim=3)
    with caplog.at_level(logging.INFO, logger="cbf_ompl"):
        robot.start_state(s)
        robot.start_state(s)
    lines = [r.getMessage() for r in caplog.records if "not used by a robot" in r.getMessage()]
    assert len(lines) == 1 and "start_yaw and start_velocity" in lines[0]


# --------------------------------------------------------------------------- OMPL spaces


def _states(robot: Robot, rng: np.random.Generator, n: int, bounds: np.ndarray) -> np.ndarray:
    D = robot.workspace_dim
    q = np.zeros((n, robot.state_dim))
    q[:, :D] = rng.uniform(bounds[:, 0], bounds[:, 1], size=(n, D))
    if isinstance(robot, Unicycle):
        q[:, D] = rng.uniform(-math.pi, math.pi, size=n)
    elif isinstance(robot, DoubleIntegrator):
        q[:, D:] = rng.uniform(-robot.v_max, robot.v_max, size=(n, D))
    return q


@pytest.mark.parametrize(("name", "dim"), CASES)
def test_ompl_space_round_trip_distance_interpolation_bounds(name: str, dim: int) -> None:
    ob = pytest.importorskip("ompl.base")
    robot = make_robot(name, dim=dim)
    bounds = np.array([(-1.0, 4.0), (0.0, 3.0), (-2.0, 2.0)][:dim])
    space = robot.make_state_space(bounds)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda s: True)
    si.setup()
    assert space.getDimension() == robot.state_dim
    rng = np.random.default_rng(3)
    qs = _states(robot, rng, 12, bounds)
    # si.allocState (freed by Python; never si.freeState): DEVELOPERS.md, the OMPL wheel's states.
    a, b, mid = si.allocState(), si.allocState(), si.allocState()
    for q0, q1 in zip(qs[:6], qs[6:]):
        robot.state_to_ompl(q0, a)
        robot.state_to_ompl(q1, b)
        np.testing.assert_array_equal(robot.state_from_ompl(a), q0)
        assert robot.position_ompl(a) == tuple(q0[:dim])
        assert all(type(v) is float for v in robot.position_ompl(a))
        # OMPL's distance is the reference point's (heading, velocity weight 0).
        assert si.distance(a, b) == pytest.approx(float(np.linalg.norm(q0[:dim] - q1[:dim])), rel=1e-12)
        assert si.satisfiesBounds(a)
        space.interpolate(a, b, 0.25, mid)
        qm = robot.state_from_ompl(mid)
        np.testing.assert_allclose(qm[:dim], q0[:dim] + 0.25 * (q1[:dim] - q0[:dim]), atol=1e-12)
        if isinstance(robot, Unicycle):
            # Along the shorter arc of the heading.
            turn = math.remainder(q1[dim] - q0[dim], 2.0 * math.pi)
            want = math.remainder(q0[dim] + 0.25 * turn, 2.0 * math.pi)
            assert math.remainder(qm[dim] - want, 2.0 * math.pi) == pytest.approx(0.0, abs=1e-12)
    # Outside the position bounds in each axis: refused.
    for axis in range(dim):
        q = qs[0].copy()
        q[axis] = bounds[axis, 1] + 0.5
        robot.state_to_ompl(q, a)
        assert not si.satisfiesBounds(a)
    if isinstance(robot, DoubleIntegrator):
        q = qs[0].copy()
        q[-1] = 1.5 * robot.v_max
        robot.state_to_ompl(q, a)
        assert not si.satisfiesBounds(a) and not robot.state_limits_ok_ompl(a)


@pytest.mark.parametrize(("name", "dim"), CASES)
def test_ompl_control_space_is_the_input_box(name: str, dim: int) -> None:
    pytest.importorskip("ompl.control")
    robot = make_robot(name, dim=dim)
    space = robot.make_state_space(np.array([(0.0, 1.0)] * dim))
    cspace = robot.make_control_space(space)
    assert cspace.getDimension() == robot.control_dim
    b = cspace.getBounds()
    np.testing.assert_array_equal([b.low[i] for i in range(dim)], robot.input_low)
    np.testing.assert_array_equal([b.high[i] for i in range(dim)], robot.input_high)
