"""Tests of cbf_ompl.ompl_edge.propagator: safety of CBF propagation, plain integration, error containment."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
from ompl import control as oc
from ompl import util as ou

from cbf_ompl.exceptions import ParameterError
from cbf_ompl.ompl_edge.propagator import CbfQpPropagator
from cbf_ompl.robots import Robot, make_robot
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.geometry.scene import Scene
from cbf_ompl.ompl_edge.setups import make_control_setup, seed_ompl, setup_parts
from cbf_ompl.steering import SteerStatus

ROBOTS = ("single-integrator", "unicycle", "double-integrator")
DT = 0.05

ou.setLogLevel(ou.LOG_WARN)


# ------------------------------------------------------------------ helpers


def independent_free(scene: Scene, x: float, y: float) -> bool:
    """Free-space test written from the scene's fields, not from its barriers.

    Each point is rotated into the obstacle's own frame and compared with
    the inflated semi-axes: (x'/a)^2 + (y'/b)^2 > 1, and must lie in the
    (inclusive) bounds.
    """
    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
    if not (x_lo <= x <= x_hi and y_lo <= y <= y_hi):
        return False
    r = scene.robot_radius
    for ob in scene.obstacles:
        phi = math.radians(ob.angle_deg)
        dx, dy = x - ob.center[0], y - ob.center[1]
        xr = math.cos(phi) * dx + math.sin(phi) * dy
        yr = -math.sin(phi) * dx + math.cos(phi) * dy
        a, b = ob.semi_axes[0] + r, ob.semi_axes[1] + r
        if (xr / a) ** 2 + (yr / b) ** 2 <= 1.0:
            return False
    return True


def limits_ok(robot: Robot, q: np.ndarray) -> bool:
    v_max = getattr(robot, "v_max", math.inf)
    return robot.name != "double-integrator" or bool(np.all(np.abs(q[2:]) <= v_max))


def random_starts(scene: Scene, robot: Robot, rng: np.random.Generator, n: int) -> list[np.ndarray]:
    """Free start states, most of them close to an obstacle so that the filter acts."""
    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
    out: list[np.ndarray] = []
    while len(out) < n:
        q = np.zeros(robot.state_dim)
        if rng.random() < 0.75 and scene.obstacles:
            ob = scene.obstacles[rng.integers(len(scene.obstacles))]
            rad = max(ob.semi_axes) + scene.robot_radius + rng.uniform(0.0, 0.4)
            t = rng.uniform(-math.pi, math.pi)
            q[:2] = (ob.center[0] + rad * math.cos(t), ob.center[1] + rad * math.sin(t))
        else:
            q[:2] = (rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi))
        if robot.name == "unicycle":
            q[2] = rng.uniform(-math.pi, math.pi)
        elif robot.name == "double-integrator":
            q[2:] = rng.uniform(-robot.v_max, robot.v_max, 2)  # type: ignore[attr-defined]
        if independent_free(scene, q[0], q[1]):
            out.append(q)
    return out


class Ompl:
    """An OMPL control SpaceInformation for allocating states and controls."""

    def __init__(self, scene: Scene, robot: Robot) -> None:
        self.setup = make_control_setup(scene, robot, dt=DT)
        self.si = self.setup.getSpaceInformation()
        self.robot = robot

    def state(self, q: np.ndarray) -> object:
        s = self.si.allocState()
        self.robot.state_to_ompl(q, s)
        return s

    def control(self, w: np.ndarray) -> object:
        c = self.si.allocControl()
        self.robot.control_to_ompl(w, c)
        return c


@pytest.fixture(scope="module")
def clutter() -> Scene:
    return load_scene("clutter")


# ------------------------------------------------------------------ safety


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_cbf_propagation_never_ends_unsafe(clutter: Scene, robot_name: str) -> None:
    robot = make_robot(robot_name)
    omp = Ompl(clutter, robot)
    cbf = CbfQpPropagator(clutter, robot, dt=DT)
    plain = CbfQpPropagator(clutter, robot, dt=DT, cbf=False)
    rng = np.random.default_rng(7)
    result = omp.si.allocState()
    moved = plain_unsafe = 0
    n = 150
    for q0 in random_starts(clutter, robot, rng, n):
        w = rng.uniform(robot.input_low, robot.input_high)
        duration = float(rng.choice([DT, 2 * DT, rng.uniform(0.01, 0.3)]))
        start, control = omp.state(q0), omp.control(w)
        cbf(start, control, duration, result)
        q = robot.state_from_ompl(result)
        assert independent_free(clutter, q[0], q[1]), (q0, w, duration, q)
        assert limits_ok(robot, q), q
        assert omp.si.isValid(result)
        moved += bool(np.linalg.norm(q[:2] - q0[:2]) > 1e-9)
        plain(start, control, duration, result)
        qp = robot.state_from_ompl(result)
        plain_unsafe += not (independent_free(clutter, qp[0], qp[1]) and limits_ok(robot, qp))
    # The check above must have had something to catch: the same motions
    # without the filter do end in collision, the filter did act, and the
    # CBF propagator still moved the robot most of the time.
    assert plain_unsafe > 0
    assert cbf.qp_solves > 0
    assert moved > n // 2
    assert cbf.errors == 0 and plain.errors == 0
    assert cbf.calls == n and cbf.steps >= n


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_plain_propagation_is_exact_integration(clutter: Scene, robot_name: str) -> None:
    robot = make_robot(robot_name)
    omp = Ompl(clutter, robot)
    plain = CbfQpPropagator(clutter, robot, dt=DT, cbf=False)
    assert plain.steering is None
    rng = np.random.default_rng(3)
    result = omp.si.allocState()
    for q0 in random_starts(clutter, robot, rng, 40):
        w = rng.uniform(robot.input_low, robot.input_high)
        duration = float(rng.uniform(0.01, 1.0))
        plain(omp.state(q0), omp.control(w), duration, result)
        expected = robot.integrate(q0[None, :], w[None, :], duration)[0]
        np.testing.assert_allclose(robot.state_from_ompl(result), expected, rtol=0, atol=1e-12)
    assert plain.qp_solves == 0 and plain.refused_steps == 0


def test_free_space_cbf_matches_plain_with_substeps() -> None:
    # Far from every obstacle the filter returns the nominal input, so the
    # sub-stepped CBF motion equals the exact one.
    scene = load_scene("empty")
    robot = make_robot("single-integrator")
    omp = Ompl(scene, robot)
    prop = CbfQpPropagator(scene, robot, dt=DT)
    q0, w = np.array([5.0, 5.0]), np.array([0.7, -0.4])
    result = omp.state(q0)
    prop(omp.state(q0), omp.control(w), 0.12, result)
    assert prop.steps == 3  # ceil(0.12 / 0.05) sub-steps of 0.04
    np.testing.assert_allclose(robot.state_from_ompl(result), q0 + 0.12 * w, atol=1e-12)
    prop.reset_counters()
    prop(omp.state(q0), omp.control(w), 3 * DT, result)  # 0.15000000000000002
    assert prop.steps == 3
    np.testing.assert_allclose(robot.state_from_ompl(result), q0 + 3 * DT * w, atol=1e-12)
    prop.reset_counters()
    prop(omp.state(q0), omp.control(w), 0.0, result)
    assert prop.steps == 0
    np.testing.assert_array_equal(robot.state_from_ompl(result), q0)


def test_result_may_alias_start(clutter: Scene) -> None:
    robot = make_robot("unicycle")
    omp = Ompl(clutter, robot)
    prop = CbfQpPropagator(clutter, robot, dt=DT)
    q0, w = np.array([2.0, 1.0, 0.3]), np.array([0.8, 1.0])
    separate = omp.state(q0)
    prop(omp.state(q0), omp.control(w), DT, separate)
    same = omp.state(q0)
    prop(same, omp.control(w), DT, same)
    np.testing.assert_array_equal(robot.state_from_ompl(same), robot.state_from_ompl(separate))


def test_refused_substep_stops_at_last_safe_state(clutter: Scene, monkeypatch: pytest.MonkeyPatch) -> None:
    robot = make_robot("single-integrator")
    omp = Ompl(clutter, robot)
    prop = CbfQpPropagator(clutter, robot, dt=DT)
    assert prop.steering is not None
    real = prop.steering.safe_step
    calls = []

    def refuse_second(q: np.ndarray, u_ref: np.ndarray, dt: float | None = None) -> tuple:
        calls.append(q.copy())
        if len(calls) == 2:
            return q.copy(), np.zeros_like(u_ref), np.array([SteerStatus.UNSAFE_STEP], dtype=np.int8)
        return real(q, u_ref, dt)

    monkeypatch.setattr(prop.steering, "safe_step", refuse_second)
    q0, w = np.array([0.6, 0.6]), np.array([0.5, 0.0])
    result = omp.state(q0)
    prop(omp.state(q0), omp.control(w), 4 * DT, result)
    assert len(calls) == 2 and prop.steps == 2 and prop.refused_steps == 1
    np.testing.assert_allclose(robot.state_from_ompl(result), q0 + DT * w, atol=1e-12)


# ------------------------------------------------------------------ errors


def test_exception_in_filter_does_not_escape(
    clutter: Scene, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    robot = make_robot("unicycle")
    omp = Ompl(clutter, robot)
    prop = CbfQpPropagator(clutter, robot, dt=DT)
    assert prop.steering is not None

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(prop.steering, "safe_step", broken)
    q0 = np.array([2.0, 1.0, 0.3])
    result = omp.state(np.array([7.0, 7.0, 1.0]))
    with caplog.at_level(logging.ERROR, logger="cbf_ompl.ompl_edge.propagator"):
        for _ in range(3):
            prop(omp.state(q0), omp.control(np.array([1.0, 0.5])), DT, result)
    np.testing.assert_array_equal(robot.state_from_ompl(result), q0)
    assert prop.errors == 3 and prop.calls == 3
    records = [r for r in caplog.records if "solver exploded" in r.getMessage()]
    assert len(records) == 1  # once per kind of error


@pytest.mark.parametrize("cbf", [True, False])
def test_bad_inputs_give_no_motion(clutter: Scene, cbf: bool) -> None:
    robot = make_robot("double-integrator")
    omp = Ompl(clutter, robot)
    prop = CbfQpPropagator(clutter, robot, dt=DT, cbf=cbf)
    q0 = np.array([0.6, 0.6, 0.1, 0.2])

    class Unreadable:
        def __getitem__(self, i: int) -> float:
            raise IndexError(i)

    cases = [
        (omp.control(np.array([0.5, 0.5])), math.nan),
        (omp.control(np.array([math.nan, 0.5])), DT),
        (Unreadable(), DT),
    ]
    for control, duration in cases:
        result = omp.state(np.array([5.0, 5.0, 0.0, 0.0]))
        prop(omp.state(q0), control, duration, result)
        np.testing.assert_array_equal(robot.state_from_ompl(result), q0)
    assert prop.errors == len(cases)


def test_exceptions_do_not_escape_an_ompl_solve(clutter: Scene, monkeypatch: pytest.MonkeyPatch) -> None:
    seed_ompl(5)
    robot = make_robot("single-integrator")
    setup = make_control_setup(clutter, robot, dt=DT)
    prop = setup_parts(setup).propagator
    assert prop is not None and prop.steering is not None

    def broken(*args: object, **kwargs: object) -> None:
        raise ZeroDivisionError("inside OMPL")

    monkeypatch.setattr(prop.steering, "safe_step", broken)
    setup.setPlanner(oc.RRT(setup.getSpaceInformation()))
    setup.solve(0.2)  # must return normally
    assert prop.errors == prop.calls > 0
    assert not setup.haveExactSolutionPath()


def test_parameters_are_checked(clutter: Scene) -> None:
    robot = make_robot("single-integrator")
    with pytest.raises(ParameterError, match="dt"):
        CbfQpPropagator(clutter, robot, dt=0.0)
    with pytest.raises(ParameterError, match="cbf"):
        CbfQpPropagator(clutter, robot, cbf="yes")  # type: ignore[arg-type]
    prop = CbfQpPropagator(clutter, robot, dt=0.1, cbf=False)
    assert "plain" in repr(prop)
    assert prop.counters() == {"calls": 0, "steps": 0, "qp_solves": 0, "refused_steps": 0, "errors": 0}
