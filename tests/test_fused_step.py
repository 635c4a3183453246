"""The fused first-order loop (cbf_ompl.fused_step) is bit-identical to the generic kernel loop.

``ScalarKernel.fused`` switches between the two; over random scenes, robot
parameters, steering settings, starts (some a hair outside an obstacle) and
targets (some inside obstacles), both must return exactly the same states,
inputs, durations, statuses, step counts, arc lengths and QP counts
(``np.array_equal``, no tolerance).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cbf_ompl import ExactSteering, ExploratorySteering, SteerStatus, fused_step, load_scene, scalar_kernel
from cbf_ompl.cbf_qp import ClassKGains
from cbf_ompl.fused_step import fused_model
from cbf_ompl.robots import DoubleIntegrator, Robot, SingleIntegrator, Unicycle
from cbf_ompl.scene import Obstacle, Scene
from cbf_ompl.steering import SteeringResult

BOX = ((0.0, 6.0), (0.0, 6.0))
FIELDS = ("states", "inputs", "durations", "num_states", "status", "arc_length", "qp_solves", "min_barrier")

obstacles = st.one_of(
    st.builds(Obstacle.circle, st.tuples(st.floats(0.5, 5.5), st.floats(0.5, 5.5)), st.floats(0.1, 1.2)),
    st.builds(
        Obstacle.ellipse,
        st.tuples(st.floats(0.5, 5.5), st.floats(0.5, 5.5)),
        st.tuples(st.floats(0.1, 1.5), st.floats(0.05, 1.0)),
        st.floats(-180.0, 180.0),
    ),
    # Thin walls: with no robot radius and an aggressive gain a step can cut
    # a corner between two free end points, which only the gate's exact
    # segment minimum and tube bound refuse.
    st.builds(
        Obstacle.ellipse,
        st.tuples(st.floats(0.5, 5.5), st.floats(0.5, 5.5)),
        st.tuples(st.floats(0.3, 2.0), st.floats(1e-3, 2e-2)),
        st.floats(-180.0, 180.0),
    ),
)

robots = st.one_of(
    st.builds(
        Unicycle,
        v_min=st.sampled_from([0.0, -0.5]),
        v_max=st.floats(0.3, 2.0),
        omega_min=st.floats(-4.0, -0.5),
        omega_max=st.floats(0.5, 4.0),
        lookahead=st.floats(0.05, 0.5),
        clf=st.sampled_from(["lookahead", "paper"]),
    ),
    st.builds(SingleIntegrator, v_max=st.floats(0.3, 2.0)),
)


def _free_point(scene: Scene, rng: np.random.Generator, near_boundary: bool) -> np.ndarray | None:
    """A free point, or (``near_boundary``) one a hair outside a random obstacle."""
    for _ in range(100):
        if near_boundary:
            o = scene.obstacles[int(rng.integers(len(scene.obstacles)))]
            a, b = o.semi_axes[0] + scene.robot_radius, o.semi_axes[1] + scene.robot_radius
            phi = rng.uniform(-np.pi, np.pi)
            scale = 1.0 + 10.0 ** rng.uniform(-9.0, -3.0)
            lx, ly = a * np.cos(phi) * scale, b * np.sin(phi) * scale
            c, s = np.cos(np.deg2rad(o.angle_deg)), np.sin(np.deg2rad(o.angle_deg))
            p = np.array(o.center, dtype=float) + np.array([c * lx - s * ly, s * lx + c * ly])
        else:
            p = rng.uniform(0.0, 6.0, size=2)
        if scene.is_free(p[None, :])[0]:
            return p
    return None


@st.composite
def problems(draw: st.DrawFn) -> dict[str, Any]:
    robot = draw(robots)
    scene = Scene(
        bounds=BOX,
        obstacles=tuple(draw(st.lists(obstacles, min_size=1, max_size=6))),
        robot_radius=draw(st.one_of(st.just(0.0), st.floats(0.0, 0.5))),
        start=(0.0, 0.0),
        goal=(6.0, 6.0),
        goal_radius=0.5,
    )
    dt = draw(st.sampled_from([0.05, 0.1]))
    settings_ = {
        "dt": dt,
        "gains": ClassKGains(draw(st.one_of(st.just(1.0 / dt), st.floats(0.5, 1.0 / dt))), 1.0),
        "margin": draw(st.sampled_from([0.0, 0.0, 0.05, 0.3])),
        "max_backtracks": draw(st.sampled_from([0, 4])),
        "clf_rate": draw(st.floats(0.5, 4.0)),
        "scalar_rows": 8,
    }
    exact = {
        "max_steps": draw(st.sampled_from([20, 100])),
        "tolerance": draw(st.sampled_from([0.02, 0.1])),
        "progress_window": draw(st.sampled_from([0, 20])),
        "reference": draw(st.sampled_from(["zero", "plan"])),
    }
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    starts, targets = [], []
    for j in range(6):
        p = _free_point(scene, rng, near_boundary=j < 2)
        if p is None:
            continue
        if j % 3 == 2:
            t_xy = np.array(scene.obstacles[int(rng.integers(len(scene.obstacles)))].center, dtype=float)
        elif j % 3 == 1:
            t_xy = p + rng.uniform(-1.5, 1.5, size=2)
        else:
            t_xy = rng.uniform(0.0, 6.0, size=2)
        start, target = np.zeros(robot.state_dim), np.zeros(robot.state_dim)
        start[:2], target[:2] = p, t_xy
        if robot.state_dim == 3:
            start[2], target[2] = rng.uniform(-np.pi, np.pi, size=2)
        starts.append(start)
        targets.append(target)
    return {
        "robot": robot,
        "scene": scene,
        "settings": settings_,
        "exact": exact,
        "starts": np.array(starts).reshape(-1, robot.state_dim),
        "targets": np.array(targets).reshape(-1, robot.state_dim),
        "box_frames": draw(st.booleans()),
        "bound_scale": draw(st.sampled_from([math.inf, 1.5])),
    }


def _assert_identical(a: SteeringResult, b: SteeringResult) -> None:
    for field in FIELDS:
        x, y = getattr(a, field), getattr(b, field)
        assert np.array_equal(x, y), field


def _both(steer: ExploratorySteering, call: Any) -> tuple[SteeringResult, SteeringResult]:
    """``call()`` on the fused and on the generic loop of ``steer``'s kernel."""
    kernel = steer.kernel
    assert kernel is not None and kernel._fused_model is not None
    kernel.fused = True
    fused = call()
    kernel.fused = False
    generic = call()
    kernel.fused = True
    return fused, generic


@settings(max_examples=60)
@given(pb=problems())
def test_fused_exploratory_steering_is_bit_identical(pb: dict[str, Any]) -> None:
    if not len(pb["starts"]):
        return
    steer = ExploratorySteering(pb["robot"], pb["scene"].barriers(), max_steps=150, **pb["settings"])
    assert steer.kernel is not None
    steer.kernel.box_frames = pb["box_frames"]
    for i in range(len(pb["starts"])):
        s, t = pb["starts"][i : i + 1], pb["targets"][i : i + 1]
        _assert_identical(*_both(steer, lambda: steer.steer(s, t)))


@settings(max_examples=60)
@given(pb=problems())
def test_fused_exact_steering_is_bit_identical(pb: dict[str, Any]) -> None:
    if not len(pb["starts"]):
        return
    steer = ExactSteering(pb["robot"], pb["scene"].barriers(), **pb["exact"], **pb["settings"])
    assert steer.kernel is not None
    steer.kernel.box_frames = pb["box_frames"]
    for i in range(len(pb["starts"])):
        s, t = pb["starts"][i : i + 1], pb["targets"][i : i + 1]
        # A finite bound exercises PRUNED (arc_limit); inf leaves it off.
        bound = np.array([pb["bound_scale"] * float(np.hypot(*(t[0, :2] - s[0, :2])))])
        _assert_identical(
            *_both(steer, lambda: steer.steer(s, t, cost_offsets=np.zeros(1), cost_bounds=bound))
        )


@pytest.mark.parametrize("kind", ["exploratory", "exact"])
@pytest.mark.parametrize("robot", [Unicycle(), SingleIntegrator()], ids=["unicycle", "single-integrator"])
def test_fused_loop_on_the_paper_scene(kind: str, robot: Robot) -> None:
    """300 fixed pairs of planner-sized steering calls; every status the loop can end with shows up."""
    scene = load_scene("paper")
    rng = np.random.default_rng(5)
    (x0, x1), (y0, y1) = scene.bounds
    n = 300
    xy = np.column_stack([rng.uniform(x0, x1, 4 * n), rng.uniform(y0, y1, 4 * n)])
    xy = xy[scene.is_free(xy)][:n]
    starts = np.zeros((n, robot.state_dim))
    starts[:, :2] = xy
    targets = starts.copy()
    ang = rng.uniform(-np.pi, np.pi, n)
    targets[:, 0] += 1.5 * np.cos(ang)
    targets[:, 1] += 1.5 * np.sin(ang)
    if robot.state_dim == 3:
        starts[:, 2] = rng.uniform(-np.pi, np.pi, n)
        targets[:, 2] = rng.uniform(-np.pi, np.pi, n)
    if kind == "exploratory":
        steer: ExploratorySteering = ExploratorySteering(robot, scene.barriers(), max_steps=40)
    else:
        steer = ExactSteering(robot, scene.barriers(), max_steps=100, tolerance=0.1, clf_rate=2.0)
    statuses = set()
    qps = 0
    for i in range(n):
        s, t = starts[i : i + 1], targets[i : i + 1]
        fused, generic = _both(steer, lambda: steer.steer(s, t))
        _assert_identical(fused, generic)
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
    _assert_identical(fused, generic)
    assert int(fused.status[0]) == SteerStatus.INTERRUPTED
    assert fused.num_states[0] == polls
