"""Random steering problems for the first-order loops' bit-equality tests.

Shared by ``tests/test_fused_step.py`` (fused Python loop against the generic
kernel loop) and ``tests/test_compiled_step.py`` (compiled loop against the
fused Python loop): random scenes with thin walls, robot parameters,
steering settings, starts (some a hair outside an obstacle) and targets
(some inside obstacles).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import strategies as st

from cbf_ompl.cbf_qp import ClassKGains
from cbf_ompl.robots import SingleIntegrator, Unicycle
from cbf_ompl.scene import Obstacle, Scene
from cbf_ompl.steering import SteeringResult

__all__ = ["FIELDS", "assert_identical", "problems"]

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
