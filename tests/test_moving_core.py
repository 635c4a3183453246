"""The native core against moving obstacles (issue 25, branch mv-core).

Every steered trajectory is checked by brute force, independent of the core:
each state at its own time, each step's chord and the robot's actual motion
(the Python robot's ``integrate`` at sub-steps) sampled densely at matching
times against the obstacles where they are then (the numpy barrier at
``p - o(tau)`` and ``Shape.distance`` of ``scene.obstacles_at(tau)``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cbf_ompl.geometry.native_scene import barrier_motions
from cbf_ompl.geometry.scene import Scene
from cbf_ompl.native import _core
from cbf_ompl.native.steering import native_core
from cbf_ompl.robots import DoubleIntegrator, SingleIntegrator, Unicycle

from moving_helpers import corridor

STATUS = _core.STEER_STATUS
FLOOR = _core.STRICT_FLOOR
DT = 0.05


# ------------------------------------------------------------------ scenes


def scene_2d(obstacles: list[dict[str, Any]], **extra: Any) -> Scene:
    return Scene.from_dict(corridor(*obstacles, **extra))


def scene_3d(obstacles: list[dict[str, Any]]) -> Scene:
    return Scene.from_dict(
        {
            "bounds": [[0, 10], [0, 5], [0, 5]],
            "start": [0.5, 2.5, 2.5],
            "goal": [9.5, 2.5, 2.5],
            "goal_radius": 0.5,
            "robot_radius": 0.2,
            "obstacles": obstacles,
        }
    )


# A circle that crosses the straight start-goal line at x = 5 around t = 4.
CROSSING_2D = [{"kind": "circle", "center": [5.0, -1.3], "radius": 0.7, "velocity": [0.0, 1.0]}]
CROSSING_BOX_2D = [{"kind": "box", "center": [5.0, -1.3], "size": [1.0, 1.4], "velocity": [0.0, 1.0]}]
# A tall box that closes the line x = 5 (with the robot's radius) for t in [2.4, 8.8]: when every robot gets there.
CROSSING_WALL_2D = [{"kind": "box", "center": [5.0, -3.1], "size": [0.6, 6.0], "velocity": [0.0, 1.0]}]
CROSSING_3D = {
    "sphere": [{"kind": "sphere", "center": [5.0, -1.3, 2.5], "radius": 0.7, "velocity": [0.0, 1.0, 0.0]}],
    "box": [{"kind": "box", "center": [5.0, 2.5, 6.3], "size": [1.0, 1.0, 1.4], "velocity": [0.0, 0.0, -1.0]}],
    "cylinder": [
        {"kind": "cylinder", "center": [5.0, -1.3, 2.5], "radius": 0.6, "length": 3.0, "velocity": [0.0, 1.0, 0.0]}
    ],
}


def robots(dim: int) -> dict[str, Any]:
    return {
        "si": SingleIntegrator(1.0, dim=dim),
        "di": DoubleIntegrator(1.0, 1.0, dim=dim),
        "uni": Unicycle(dim=dim) if dim == 2 else Unicycle(vz_max=1.0, dim=3),
    }


def core_for(robot: Any, scene: Scene) -> Any:
    core = native_core(
        robot,
        scene.barriers(),
        backend="daqp",
        dt=DT,
        alpha1=1.0,
        alpha2=1.0,
        margin=0.0,
        clf_rate=1.0,
        slack_weight=1e3,
        max_backtracks=4,
    )
    assert core is not None
    return core


def state(robot: Any, p: list[float], heading: float = 0.0) -> np.ndarray:
    q = np.zeros(robot.state_dim)
    q[: len(p)] = p
    if isinstance(robot, Unicycle):
        q[robot.yaw_index] = heading
    return q


def explore(core: Any, q0: np.ndarray, target: np.ndarray, steps: int, t0: float = 0.0) -> dict[str, Any]:
    S, I, T, n, status, _, _ = core.explore(q0[None, :].copy(), target[None, :].copy(), steps, None, 0, 1e-3, t0)
    k = int(n[0])
    return {"states": S[0, :k], "inputs": I[0, : k - 1], "durations": T[0, : k - 1], "status": int(status[0]), "t0": t0}


def exact(
    core: Any, q0: np.ndarray, target: np.ndarray, t0: float = 0.0, max_steps: int = 400, filtered: bool = False
) -> dict[str, Any]:
    o = _core.ExactOptions()
    o.max_steps = max_steps
    o.filtered_connection = filtered
    S, I, T, n, status, _, _ = core.exact(
        q0[None, :].copy(), target[None, :].copy(), o, np.zeros(1), np.full(1, np.inf), False, None, t0
    )
    k = int(n[0])
    return {"states": S[0, :k], "inputs": I[0, : k - 1], "durations": T[0, : k - 1], "status": int(status[0]), "t0": t0}


def times_of(t0: float, durations: np.ndarray) -> np.ndarray:
    """State times, summed one duration at a time (the contract)."""
    out = [t0]
    for d in durations:
        out.append(out[-1] + float(d))
    return np.array(out)


# ------------------------------------------------------------ brute force


def clearance(scene: Scene, points: np.ndarray, taus: np.ndarray) -> tuple[float, float]:
    """(smallest obstacle barrier, smallest distance minus the robot radius) of points at their times.

    The barrier of obstacle i at time tau is its t = 0 numpy barrier at
    p - o_i(tau); the distance is Shape.distance of the obstacle moved there.
    """
    D = scene.dim
    worst_h, worst_d = math.inf, math.inf
    for bar in scene.obstacle_barriers():
        for k in range(bar.num_barriers):
            i = scene.obstacle_index(bar.native_name, k)
            m = None if i is None else scene.motion(i)
            off = np.zeros((len(points), D)) if m is None else np.atleast_2d(m.offset(taus))
            rel = points - off
            worst_h = min(worst_h, float(bar.compute_barrier(rel)[:, k].min()))
            if i is not None:
                worst_d = min(worst_d, float((scene.obstacles[i].distance(rel) - scene.robot_radius).min()))
    return worst_h, worst_d


def check_trajectory(scene: Scene, robot: Any, tr: dict[str, Any], sub: int = 16) -> None:
    """Every state, chord and actual motion of a trajectory is safe at its own times (no tolerance)."""
    D = scene.dim
    S, W, T = tr["states"], tr["inputs"], tr["durations"]
    times = times_of(tr["t0"], T)
    pts, taus = [S[:, :D]], [times]
    s = np.linspace(0.0, 1.0, sub + 1)[1:-1]
    for k in range(len(T)):
        p0, p1 = S[k, :D], S[k + 1, :D]
        pts.append(p0 + s[:, None] * (p1 - p0))  # the chord at matching times
        taus.append(times[k] + s * T[k])
        q = np.repeat(S[k][None, :], len(s), axis=0)
        w = np.repeat(W[k][None, :], len(s), axis=0)
        pts.append(robot.integrate(q, w, s * T[k])[:, :D])  # the actual motion
        taus.append(times[k] + s * T[k])
    P, tt = np.vstack(pts), np.concatenate(taus)
    h, d = clearance(scene, P, tt)
    assert h > FLOOR, f"barrier {h} along the trajectory"
    assert d > 0.0, f"distance below the robot radius by {-d}"
    assert scene.bounds_barrier().compute_barrier(P).min() >= 0.0


# -------------------------------------------------------------- the tests


@pytest.mark.parametrize("name", ["si", "di", "uni"])
@pytest.mark.parametrize("obstacles", [CROSSING_2D, CROSSING_BOX_2D], ids=["circle", "box"])
def test_2d_steering_is_safe_at_its_times(name: str, obstacles: list[dict[str, Any]]) -> None:
    scene = scene_2d(obstacles)
    robot = robots(2)[name]
    core = core_for(robot, scene)
    assert core.is_moving
    q0, goal = state(robot, [1.0, 2.5]), state(robot, [9.0, 2.5])
    for t0 in (0.0, 0.7):
        tr = explore(core, q0, goal, 300, t0)
        assert len(tr["durations"]) > 20
        check_trajectory(scene, robot, tr)
        tr = exact(core, q0, goal, t0)
        assert len(tr["durations"]) > 20
        check_trajectory(scene, robot, tr)


@pytest.mark.parametrize("name", ["si", "di", "uni"])
@pytest.mark.parametrize("shape", ["sphere", "box", "cylinder"])
def test_3d_steering_is_safe_at_its_times(name: str, shape: str) -> None:
    scene = scene_3d(CROSSING_3D[shape])
    robot = robots(3)[name]
    core = core_for(robot, scene)
    q0, goal = state(robot, [1.0, 2.5, 2.5]), state(robot, [9.0, 2.5, 2.5])
    tr = explore(core, q0, goal, 300)
    assert len(tr["durations"]) > 20
    check_trajectory(scene, robot, tr)
    tr = exact(core, q0, goal, 0.3)
    assert len(tr["durations"]) > 20
    check_trajectory(scene, robot, tr)


@pytest.mark.parametrize("name", ["si", "di", "uni"])
def test_ignoring_the_motion_collides(name: str) -> None:
    """Steered as if the obstacle stood still, the path hits it; steered in time, it does not."""
    scene = scene_2d(CROSSING_WALL_2D)
    static = scene.snapshot(0.0)
    robot = robots(2)[name]
    q0, goal = state(robot, [1.0, 2.5]), state(robot, [9.0, 2.5])
    blind = explore(core_for(robot, static), q0, goal, 300)
    assert blind["status"] == STATUS["COMPLETED"]
    check_trajectory(static, robot, blind)  # safe against the static copy ...
    with pytest.raises(AssertionError):
        check_trajectory(scene, robot, blind)  # ... but it hits the moving obstacle
    timed = explore(core_for(robot, scene), q0, goal, 300)
    check_trajectory(scene, robot, timed)
    # The timed run had to deviate from the blind one: it stops short of the wall.
    assert timed["states"][-1, 0] < 4.7 < blind["states"][-1, 0]


@pytest.mark.parametrize("name", ["si", "di", "uni"])
def test_filtered_connection_and_safe_step_in_time(name: str) -> None:
    """The control setups' pieces: a filtered terminal connection, and single filtered steps at given times."""
    scene = scene_2d(CROSSING_2D)
    robot = robots(2)[name]
    core = core_for(robot, scene)
    q0, goal = state(robot, [1.0, 2.5]), state(robot, [9.0, 2.5])
    tr = exact(core, q0, goal, 0.4, filtered=True)
    assert len(tr["durations"]) > 20
    check_trajectory(scene, robot, tr)
    # Steps of the open-loop push straight at the obstacle's path, one at a time from t = 2.
    q, t = state(robot, [3.5, 2.5]), 2.0
    u = np.zeros(robot.control_dim)
    u[0] = 1.0
    states, inputs, durations = [q], [], []
    for _ in range(60):
        q1, w, status, _ = core.safe_step(q, u, DT, t)
        if status != STATUS["RUNNING"]:
            break
        states.append(q1), inputs.append(w), durations.append(DT)
        q, t = q1, t + DT
    assert len(durations) >= 20
    check_trajectory(scene, robot, {"states": np.array(states), "inputs": np.array(inputs),
                                    "durations": np.array(durations), "t0": 2.0})


def test_times_are_the_sequential_sum() -> None:
    """The core's clock after a run is the start time plus the durations added one at a time, bit for bit."""
    scene = scene_2d(CROSSING_2D)
    for robot in robots(2).values():
        core = core_for(robot, scene)
        q0, goal = state(robot, [1.0, 2.5]), state(robot, [9.0, 2.5])
        for t0 in (0.1, 0.7):
            tr = exact(core, q0, goal, t0)
            assert tr["status"] == STATUS["REACHED"]
            assert core.time == times_of(t0, tr["durations"])[-1]
            assert core.time == np.cumsum(np.concatenate([[t0], tr["durations"]]))[-1]
            tr = explore(core, q0, goal, 150, t0)
            assert core.time == times_of(t0, tr["durations"])[-1]
    # A moving scene steered from t0 differs from the same steered from 0: time matters.
    robot = SingleIntegrator(1.0)
    core = core_for(robot, scene)
    q0, goal = state(robot, [1.0, 2.5]), state(robot, [9.0, 2.5])
    a, b = exact(core, q0, goal, 0.7), exact(core, q0, goal, 0.0)
    n = min(len(a["states"]), len(b["states"]))
    assert not np.array_equal(a["states"][:n], b["states"][:n])


def test_start_times_per_pair() -> None:
    scene = scene_2d(CROSSING_2D)
    robot = SingleIntegrator(1.0)
    core = core_for(robot, scene)
    starts = np.array([[1.0, 2.5], [1.0, 2.0]])
    goals = np.array([[9.0, 2.5], [9.0, 2.0]])
    t0 = np.array([0.7, 0.2])
    S, _, _, n, _, _, _ = core.explore(starts, goals, 200, None, 0, 1e-3, t0)
    for i in range(2):
        one = explore(core, starts[i], goals[i], 200, float(t0[i]))
        np.testing.assert_array_equal(S[i, : int(n[i])], one["states"])
    with pytest.raises(ValueError, match="one start time per pair"):
        core.explore(starts, goals, 200, None, 0, 1e-3, np.zeros(3))


# A circle moving on a path whose knots fall inside steps (dt = 0.05): it
# sweeps down onto the line y = 2.5 at t = 2.013 and back up.
KNOTTED = [
    {
        "kind": "circle",
        "radius": 0.5,
        "path": [[0.0, 3.0, 4.5], [1.3131, 3.0, 4.5], [2.0131, 3.0, 2.5], [2.7177, 3.0, 4.5]],
    }
]


@pytest.mark.parametrize("name", ["si", "di", "uni"])
def test_knot_straddling_steps(name: str) -> None:
    scene = scene_2d(KNOTTED)
    robot = robots(2)[name]
    core = core_for(robot, scene)
    m = scene.motion(0)
    q0, goal = state(robot, [1.0, 2.5]), state(robot, [9.0, 2.5])
    for t0 in (0.0, 0.013):
        for tr in (explore(core, q0, goal, 300, t0), exact(core, q0, goal, t0)):
            times = times_of(t0, tr["durations"])
            straddled = sum(m.knots_between(a, b).size for a, b in zip(times[:-1], times[1:], strict=True))
            assert straddled >= 1
            check_trajectory(scene, robot, tr, sub=24)


def test_gate_splits_steps_at_knots() -> None:
    """A step whose ends are clear but through which the obstacle passes at a knot is refused."""
    # The obstacle dips onto the chord's middle at the knot t = 1.025 and is far away at both ends.
    obs = [{"kind": "circle", "radius": 0.3, "path": [[1.0, 5.0, 4.5], [1.025, 5.0, 2.5], [1.05, 5.0, 4.5]]}]
    scene = scene_2d(obs)
    robot = SingleIntegrator(1.0)
    core = core_for(robot, scene)
    q = np.array([4.975, 2.5])
    w = np.array([1.0, 0.0])
    ok, q1 = _core._testing.gate(core, q, w, DT, 1.0)
    assert not ok
    # Brute force agrees: the chord's middle is inside the obstacle at the knot.
    h, _ = clearance(scene, np.array([[5.0, 2.5]]), np.array([1.025]))
    assert h < 0.0
    # Without the knot inside the step (a step one dt later) the same chord is clear.
    ok_later, _ = _core._testing.gate(core, q, w, DT, 1.05)
    assert ok_later
    # The end points alone are clear at their times, so only the split finds it.
    h_ends, _ = clearance(scene, np.array([q, q1]), np.array([1.0, 1.05]))
    assert h_ends > 0.0


@settings(max_examples=60, deadline=None)
@given(
    y=st.floats(1.0, 4.0),
    vx=st.floats(-1.0, 1.0),
    vy=st.floats(-1.0, 1.0),
    k1=st.floats(0.001, 0.049),
    dy=st.floats(-2.0, 2.0),
    t=st.floats(0.0, 2.0),
)
def test_gate_is_sound_against_brute_force(y: float, vx: float, vy: float, k1: float, dy: float, t: float) -> None:
    """Whenever the gate admits a step, dense sampling at matching times finds no collision."""
    obs = [{"kind": "circle", "radius": 0.3, "path": [[t, 5.0, y], [t + k1, 5.0, y + dy], [t + 0.05, 5.0, y]]}]
    scene = scene_2d(obs)
    for robot, w in ((SingleIntegrator(1.0), np.array([vx, vy])), (Unicycle(), np.array([abs(vx), 3.0 * vy]))):
        core = core_for(robot, scene)
        q = state(robot, [4.97, 2.5], 0.3)
        ok, q1 = _core._testing.gate(core, q, w, DT, t)
        if ok:
            check_trajectory(scene, robot, {"states": np.array([q, q1]), "inputs": w[None, :],
                                            "durations": np.array([DT]), "t0": t}, sub=64)


def test_unicycle_timed_deviation_bounds_the_time_matched_gap() -> None:
    robot = Unicycle()
    core = core_for(robot, scene_2d(CROSSING_2D))
    rng = np.random.default_rng(4)
    for _ in range(200):
        q = np.array([1.0, 1.0, rng.uniform(-math.pi, math.pi)])
        w = np.array([rng.uniform(0.0, 1.0), rng.uniform(-3.0, 3.0)])
        dt = rng.uniform(0.01, 3.0)
        dev = _core._testing.timed_chord_deviation(core, q, w, dt)
        assert dev >= _core._testing.chord_deviation(core, q, w, dt)
        s = np.linspace(0.0, 1.0, 201)
        x = robot.integrate(np.repeat(q[None, :], s.size, 0), np.repeat(w[None, :], s.size, 0), s * dt)[:, :2]
        chord = x[0] + s[:, None] * (x[-1] - x[0])
        assert np.linalg.norm(x - chord, axis=1).max() <= dev * (1 + 1e-9) + 1e-12


def numpy_h(scene: Scene, p: np.ndarray, t: float) -> np.ndarray:
    """Obstacle barrier values (slot order) at p and time t, from the numpy barriers."""
    out = []
    for bar in scene.obstacle_barriers():
        for k in range(bar.num_barriers):
            i = scene.obstacle_index(bar.native_name, k)
            m = None if i is None else scene.motion(i)
            rel = p if m is None else p - m.offset(t)
            out.append(bar.compute_barrier(rel[None, :])[0, k])
    return np.array(out)


@pytest.mark.parametrize("name", ["si", "uni"])
def test_row_has_the_time_derivative(name: str) -> None:
    """Relative degree 1: b = alpha1 h + dh/dt, dh/dt by central finite differences."""
    obs = [
        {"kind": "circle", "center": [5.0, 1.0], "radius": 0.5, "velocity": [0.3, 0.8]},
        {"kind": "ellipse", "semi_axes": [0.6, 0.3], "angle_deg": 20.0, "path": [[0, 3, 4], [4, 3.5, 1]]},
        {"kind": "box", "center": [7.0, 3.5], "size": [0.8, 0.6], "angle_deg": 10.0, "velocity": [-0.5, -0.2]},
    ]
    scene = scene_2d(obs)
    robot = robots(2)[name]
    core = core_for(robot, scene)
    q = state(robot, [4.0, 2.2], 0.4)
    for t in (0.5, 1.7, 3.2):
        ok, a, b, n = _core._testing.cbf_rows(core, q, t)
        assert ok and n == 3 + 4  # three obstacles, four bounds
        h = numpy_h(scene, q[:2], t)
        eps = 1e-5
        dh = (numpy_h(scene, q[:2], t + eps) - numpy_h(scene, q[:2], t - eps)) / (2 * eps)
        np.testing.assert_allclose(b[:3] - h, dh, rtol=1e-6, atol=1e-7)
        assert np.abs(dh).min() > 1e-3  # the term is really there


def test_double_integrator_row_uses_the_relative_velocity() -> None:
    scene = scene_2d([{"kind": "circle", "center": [5.0, 1.0], "radius": 0.5, "velocity": [0.3, 0.8]}])
    robot = DoubleIntegrator()
    t = 1.25
    v_obs = scene.motion(0).velocity(t)
    q = np.array([4.0, 2.2, 0.4, -0.3])
    _, a, b, n = _core._testing.cbf_rows(core_for(robot, scene), q, t)
    # The same row from a static copy at time t with the robot's velocity relative to the obstacle.
    q_rel = q.copy()
    q_rel[2:] -= v_obs
    _, a_s, b_s, _ = _core._testing.cbf_rows(core_for(robot, scene.snapshot(t)), q_rel, 0.0)
    np.testing.assert_allclose(a[0], a_s[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b[0], b_s[0], rtol=1e-9, atol=1e-12)
    _, _, b_0, _ = _core._testing.cbf_rows(core_for(robot, scene.snapshot(t)), q, 0.0)
    assert abs(b[0] - b_0[0]) > 1e-3


def test_static_scene_ignores_time() -> None:
    scene = scene_2d([{"kind": "circle", "center": [5.0, 2.4], "radius": 0.7}])
    for robot in robots(2).values():
        core = core_for(robot, scene)
        assert not core.is_moving
        q0, goal = state(robot, [1.0, 2.5]), state(robot, [9.0, 2.5])
        a, b = exact(core, q0, goal, 0.0), exact(core, q0, goal, 7.5)
        np.testing.assert_array_equal(a["states"], b["states"])
        a, b = explore(core, q0, goal, 200, 0.0), explore(core, q0, goal, 200, 7.5)
        np.testing.assert_array_equal(a["states"], b["states"])


# --------------------------------------------------------- free-space checks


MIXED = [
    {"kind": "circle", "center": [5.0, 1.0], "radius": 0.5, "velocity": [0.3, 0.8]},
    {"kind": "ellipse", "semi_axes": [0.6, 0.3], "angle_deg": 20.0, "path": [[0, 3, 4], [1, 3.5, 1], [2, 2, 2]]},
    {"kind": "box", "center": [7.0, 3.5], "size": [0.8, 0.6], "angle_deg": 10.0, "velocity": [-0.5, -0.2]},
    {"kind": "circle", "center": [8.0, 1.0], "radius": 0.4},
]


def test_native_scene_refuses_timeless_questions() -> None:
    scene = scene_2d(MIXED)
    ns = scene.native_scene()
    assert ns.is_moving
    with pytest.raises(ValueError, match="moving obstacles"):
        ns.point_free((1.0, 1.0))
    with pytest.raises(ValueError, match="moving obstacles"):
        ns.segment_free(np.zeros((1, 2)), np.ones((1, 2)))
    # The Scene's own time-less checks ask the native scene, so they refuse too.
    with pytest.raises(ValueError, match="moving obstacles"):
        scene.point_free((1.0, 1.0))
    with pytest.raises(ValueError, match="moving obstacles"):
        scene.is_free(np.ones((1, 2)))
    # The steerer and the scene both get the motions from the barriers themselves.
    motions = barrier_motions(scene.barriers())
    assert motions is not None and sorted(motions) == ["box", "ellipse"]
    assert [k for k, _ in motions["ellipse"]] == [0, 1]
    assert not scene.snapshot(1.0).native_scene().is_moving
    assert barrier_motions(scene.snapshot(1.0).barriers()) is None


@settings(max_examples=40, deadline=None)
@given(
    x=st.floats(0.5, 9.5), y=st.floats(0.5, 4.5), t=st.floats(0.0, 3.0),
)
def test_point_free_at_matches_the_model(x: float, y: float, t: float) -> None:
    scene = _MIXED_SCENE
    p = np.array([x, y])
    expect = bool(numpy_h(scene, p, t).min() > FLOOR)
    assert scene.native_scene().point_free_at((x, y), t) == expect
    assert scene.native_scene().is_free_at(p[None, :], np.array([t]))[0] == expect


@settings(max_examples=60, deadline=None)
@given(
    x0=st.floats(0.5, 9.5), y0=st.floats(0.5, 4.5), x1=st.floats(0.5, 9.5), y1=st.floats(0.5, 4.5),
    t0=st.floats(0.0, 2.5), dt=st.floats(0.0, 1.5),
)
def test_segment_free_at_is_exact(x0: float, y0: float, x1: float, y1: float, t0: float, dt: float) -> None:
    scene = _MIXED_SCENE
    ns = scene.native_scene()
    p0, p1, t1 = np.array([x0, y0]), np.array([x1, y1]), t0 + dt
    free = ns.segment_free_at((x0, y0), t0, (x1, y1), t1)
    s = np.linspace(0.0, 1.0, 401)
    pts = p0 + s[:, None] * (p1 - p0)
    h, _ = clearance(scene, pts, t0 + s * (t1 - t0))
    if free:
        assert h > FLOOR  # sound
    if h <= FLOOR:
        assert not free
    # Walked backwards it is the same set; the batched form agrees.
    assert ns.segment_free_at((x1, y1), t1, (x0, y0), t0) == free
    assert ns.segments_free_at(p0[None, :], np.array([t0]), p1[None, :], np.array([t1]))[0] == free


def test_segment_free_at_catches_a_knot_between_clear_ends() -> None:
    obs = [{"kind": "circle", "radius": 0.3, "path": [[1.0, 5.0, 4.5], [1.5, 5.0, 2.5], [2.0, 5.0, 4.5]]}]
    ns = scene_2d(obs).native_scene()
    assert ns.point_free_at((4.0, 2.5), 1.0) and ns.point_free_at((6.0, 2.5), 2.0)
    assert not ns.segment_free_at((4.0, 2.5), 1.0, (6.0, 2.5), 2.0)
    assert ns.segment_free_at((4.0, 2.5), 2.0, (6.0, 2.5), 3.0)


def test_motion_rows_are_validated() -> None:
    rows = {"ellipse": np.array([[5.0, 2.5, 1.0, 0.0, 0.0, 1.0, 1.0, 1.0]])}
    good = np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    assert _core.NativeScene2D(rows, {"ellipse": [(0, good)]}).is_moving
    bad = {
        "count": np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
        "length": np.array([1.0, 0.0, 0.0, 0.0, 1.0]),
        "order": np.array([2.0, 1.0, 1.0, 0, 0, 0, 0, 0, 0]),
        "nan": np.array([1.0, 0.0, 0.0, np.nan, 1.0, 0.0]),
    }
    for why, row in bad.items():
        with pytest.raises(ValueError, match="motion row"):
            _core.NativeScene2D(rows, {"ellipse": [(0, row)]})
    with pytest.raises(ValueError, match="no such shape"):
        _core.NativeScene2D(rows, {"ellipse": [(1, good)]})
    with pytest.raises(ValueError, match="twice"):
        _core.NativeScene2D(rows, {"ellipse": [(0, good), (0, good)]})
    with pytest.raises(ValueError, match="bounds do not move"):
        _core.NativeScene2D(rows, {"half_plane": [(0, good)]})
    with pytest.raises(ValueError, match="not a shape slot"):
        _core.NativeScene2D(rows, {"blob": []})


def test_core_offsets_match_the_model() -> None:
    """The core evaluates o(t) as Motion.offset does: a point at the obstacle's moved centre is its centre."""
    scene = _MIXED_SCENE
    m = scene.motion(1)
    ns = scene.native_scene()
    for t in (-1.0, 0.0, 0.37, 1.0, 1.5, 2.0, 5.0):
        c = np.asarray(scene.obstacles_at(t)[1].center)
        assert not ns.point_free_at(tuple(c), t)
        h = numpy_h(scene, c, t)[1]
        assert h == pytest.approx(-1.0)
    assert m is not None


_MIXED_SCENE = scene_2d(MIXED)
