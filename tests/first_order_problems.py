"""Random steering problems for the first-order loops' bit-equality tests.

Shared by ``tests/test_fused_step.py`` (fused Python loop against the generic
kernel loop) and ``tests/test_compiled_step.py`` (compiled loop against the
fused Python loop): random scenes with thin walls, robot parameters,
steering settings, starts (some a hair outside an obstacle) and targets
(some inside obstacles).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from hypothesis import strategies as st

from cbf_ompl import ExactSteering, ExploratorySteering, load_scene
from cbf_ompl.cbf_qp import ClassKGains
from cbf_ompl.robots import Robot, SingleIntegrator, Unicycle
from cbf_ompl.scene import Obstacle, Scene
from cbf_ompl.steering import SteeringResult

#: ``both(steer, call)`` runs ``call()`` on the two loops under test and returns both results.
Both = Callable[[ExploratorySteering, Callable[[], SteeringResult]], tuple[SteeringResult, SteeringResult]]

__all__ = ["FIELDS", "assert_identical", "check_exact", "check_exploratory", "paper_pairs", "problems"]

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


def assert_identical(a: SteeringResult, b: SteeringResult) -> None:
    """Every field of two steering results equal, bit for bit."""
    for field in FIELDS:
        x, y = getattr(a, field), getattr(b, field)
        assert np.array_equal(x, y), field


def check_exploratory(pb: dict[str, Any], both: Both) -> None:
    """Exploratory steering of every pair of a :func:`problems` draw gives the same result on both loops."""
    if not len(pb["starts"]):
        return
    steer = ExploratorySteering(pb["robot"], pb["scene"].barriers(), max_steps=150, **pb["settings"])
    assert steer.kernel is not None
    steer.kernel.box_frames = pb["box_frames"]
    for i in range(len(pb["starts"])):
        s, t = pb["starts"][i : i + 1], pb["targets"][i : i + 1]
        assert_identical(*both(steer, lambda: steer.steer(s, t)))


def check_exact(pb: dict[str, Any], both: Both) -> None:
    """Exact steering of every pair of a :func:`problems` draw gives the same result on both loops."""
    if not len(pb["starts"]):
        return
    steer = ExactSteering(pb["robot"], pb["scene"].barriers(), **pb["exact"], **pb["settings"])
    assert steer.kernel is not None
    steer.kernel.box_frames = pb["box_frames"]
    for i in range(len(pb["starts"])):
        s, t = pb["starts"][i : i + 1], pb["targets"][i : i + 1]
        # A finite bound exercises PRUNED (arc_limit); inf leaves it off.
        bound = np.array([pb["bound_scale"] * float(np.hypot(*(t[0, :2] - s[0, :2])))])
        assert_identical(*both(steer, lambda: steer.steer(s, t, cost_offsets=np.zeros(1), cost_bounds=bound)))


def paper_pairs(robot: Robot, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` free starts on the ``paper`` scene with targets 1.5 m away (planner-sized steering calls)."""
    scene = load_scene("paper")
    rng = np.random.default_rng(seed)
    (x0, x1), (y0, y1) = scene.bounds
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
    return starts, targets
