"""The safety contract of steering, checked with hypothesis.

Over random scenes (random circles and ellipses in a box, random robot
radius), random free starts (some placed a hair outside an obstacle),
random targets (some inside obstacles), for all three robots and for both
:class:`ExploratorySteering` and :class:`ExactSteering`, every returned
trajectory must satisfy:

- every state is strictly outside every inflated ellipse and inside the
  bounds (inclusive);
- the straight segment between consecutive states is free;
- the double integrator's velocities stay within its box;
- every physical input lies in the input box, every duration is positive,
  and each recorded state is what the robot reaches by holding the recorded
  input from the previous state (so the trajectory is the one a robot would
  drive, not just a list of safe points).

Freedom is decided by an *independent* geometry implementation written here
(rotate into each ellipse's frame and test :math:`(x/a)^2 + (y/b)^2 > 1`;
closed-form minimum of that quadratic along each segment), not by
:mod:`cbf_ompl.geometry.barriers`. The only tolerance is a relative 1e-12 on the
independent arithmetic (the two implementations round differently); the
library's own strict test is asserted with no tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.typing import NDArray

from cbf_ompl.geometry.shapes._ellipse_geometry import inflated_semi_axes
from cbf_ompl.geometry.barriers import STRICT_FLOOR
from cbf_ompl.robots import DoubleIntegrator, Robot, Unicycle, make_robot
from cbf_ompl.geometry.shapes.ellipse import Ellipse
from cbf_ompl.geometry.scene import Scene
from cbf_ompl.steering import ClassKGains, ExactSteering, ExploratorySteering, SteerStatus, SteeringResult
from cbf_ompl.app.verify import verify_path

FloatArray = NDArray[np.float64]

ROBOT_NAMES = ["unicycle", "single-integrator", "double-integrator"]
STEERINGS = {"exploratory": ExploratorySteering, "exact": ExactSteering}
BOX = ((0.0, 6.0), (0.0, 6.0))
#: Relative slack of the independent geometry's arithmetic (not of the contract).
GEOMETRY_RTOL = 1e-12


# --------------------------------------------------------------------------- independent geometry


@dataclass(frozen=True)
class Geometry:
    """Inflated ellipses and bounds, evaluated without cbf_ompl.geometry.barriers."""

    centers: FloatArray  # (K, 2)
    a: FloatArray  # (K,) inflated semi-axis along the angle
    b: FloatArray  # (K,)
    cos: FloatArray  # (K,)
    sin: FloatArray  # (K,)
    bounds: tuple[tuple[float, float], tuple[float, float]]

    @classmethod
    def of(cls, scene: Scene) -> Geometry:
        obs = scene.obstacles
        # The scene's inflated semi-axes (the definition of free space; the
        # containment proof of the inflation is tests/test_inflation.py).
        semi = inflated_semi_axes([o.semi_axes for o in obs], scene.robot_radius, scene.inflation)
        ang = np.array([np.deg2rad(o.angle_deg) for o in obs])
        return cls(
            centers=np.array([o.center for o in obs], dtype=float).reshape(-1, 2),
            a=semi[:, 0],
            b=semi[:, 1],
            cos=np.cos(ang),
            sin=np.sin(ang),
            bounds=scene.bounds,
        )

    def local(self, p: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Points in each ellipse's frame, scaled to the unit circle: two ``(N, K)`` arrays."""
        dx = p[:, 0:1] - self.centers[None, :, 0]
        dy = p[:, 1:2] - self.centers[None, :, 1]
        x = (self.cos * dx + self.sin * dy) / self.a
        y = (-self.sin * dx + self.cos * dy) / self.b
        return x, y

    def outside_all(self, p: FloatArray) -> NDArray[np.bool_]:
        """Strictly outside every ellipse (up to the arithmetic slack), shape ``(N,)``."""
        x, y = self.local(p)
        return np.all(x * x + y * y > 1.0 - GEOMETRY_RTOL, axis=1)

    def in_bounds(self, p: FloatArray) -> NDArray[np.bool_]:
        (x0, x1), (y0, y1) = self.bounds
        return (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)

    def segment_min(self, p0: FloatArray, p1: FloatArray) -> FloatArray:
        """Closed-form min over s in [0, 1] of (x/a)^2 + (y/b)^2 along each segment, ``(N, K)``."""
        x0, y0 = self.local(p0)
        x1, y1 = self.local(p1)
        dx, dy = x1 - x0, y1 - y0
        dd = dx * dx + dy * dy
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(dd > 0.0, -(x0 * dx + y0 * dy) / dd, 0.0)
        s = np.clip(s, 0.0, 1.0)
        x, y = x0 + s * dx, y0 + s * dy
        return np.minimum(np.minimum(x0 * x0 + y0 * y0, x1 * x1 + y1 * y1), x * x + y * y)

    def segments_free(self, p0: FloatArray, p1: FloatArray) -> NDArray[np.bool_]:
        """Whole straight segments strictly outside every ellipse and inside the bounds (convex)."""
        ok = np.all(self.segment_min(p0, p1) > 1.0 - GEOMETRY_RTOL, axis=1)
        return ok & self.in_bounds(p0) & self.in_bounds(p1)


def state_difference(robot: Robot, a: FloatArray, b: FloatArray) -> FloatArray:
    d = a - b
    for i in robot.angle_indices:
        d[..., i] = np.mod(d[..., i] + np.pi, 2.0 * np.pi) - np.pi
    return d


def check_driven_path(
    robot: Robot, geo: Geometry, S: FloatArray, W: FloatArray, T: FloatArray, where: str
) -> None:
    """Sample every step's continuous motion at <= 1 mm spacing and check it is free."""
    # Upper bound of the reference point's speed over each step, for the spacing.
    if isinstance(robot, DoubleIntegrator):
        speed = np.linalg.norm(S[:-1, 2:], axis=1) + np.linalg.norm(W, axis=1) * T
    elif isinstance(robot, Unicycle):
        speed = np.abs(W[:, 0])
    else:
        speed = np.linalg.norm(W, axis=1)
    n = np.maximum(2, np.ceil(speed * T / 1e-3).astype(int) + 1)
    rows = np.repeat(np.arange(len(T)), n)
    frac = np.concatenate([np.linspace(0.0, 1.0, k) for k in n])
    pts = robot.integrate(S[rows], W[rows], T[rows] * frac)
    p = robot.position(pts)
    bad = ~(geo.outside_all(p) & geo.in_bounds(p))
    assert not bad.any(), f"{where}: driven path leaves the free space in step {int(rows[bad][0])} at {p[bad][0]}"


def check_result(
    robot: Robot,
    scene: Scene,
    starts: FloatArray,
    targets: FloatArray,
    res: SteeringResult,
    tolerance: float | None,
    *,
    driven_path: bool | None = None,
) -> None:
    """Assert the whole safety contract on every trajectory of ``res``.

    ``driven_path`` (default on) also checks the continuous motion between
    samples: the unicycle's arcs and the double integrator's parabolas, which
    the gate bounds by a tube around each chord (``Robot.chord_deviation``;
    see test_double_integrator_driven_path_between_samples).
    """
    if driven_path is None:
        driven_path = True
    geo = Geometry.of(scene)
    barriers = scene.barriers()
    assert len(res) == len(starts)
    for i in range(len(res)):
        tr = res.trajectory(i)
        S = tr.states
        where = f"trajectory {i} (status {tr.status.name}, {tr.num_steps} steps)"
        assert tr.status != SteerStatus.RUNNING, where
        np.testing.assert_array_equal(S[0], starts[i], err_msg=where)
        p = robot.position(S)
        # States: independent geometry, and the library's own strict test.
        assert np.all(geo.outside_all(p)), where
        assert np.all(geo.in_bounds(p)), where
        assert np.all(barriers.is_safe(p)), where
        if tr.num_steps == 0:
            continue
        # Segments between consecutive states.
        assert np.all(geo.segments_free(p[:-1], p[1:])), where
        # Internal limits and input box, with no tolerance.
        if isinstance(robot, DoubleIntegrator):
            assert np.all(np.abs(S[:, 2:]) <= robot.v_max), where
        assert np.all(tr.inputs >= robot.input_low) and np.all(tr.inputs <= robot.input_high), where
        assert np.all(tr.durations > 0.0), where
        # Each state is reached by holding the recorded input (the terminal
        # connection snaps its last state to the target within 1e-6).
        replay = robot.integrate(S[:-1], tr.inputs, tr.durations)
        np.testing.assert_allclose(state_difference(robot, replay, S[1:]), 0.0, atol=1e-6, err_msg=where)
        # The path the robot actually drives between samples (an arc for the
        # unicycle, a parabola for the double integrator), sampled at <= 1 mm.
        if driven_path:
            check_driven_path(robot, geo, tr.states, tr.inputs, tr.durations, where)
        # The package's independent verifier (1 mm sampling of every segment, the input box).
        assert verify_path(S, scene, robot, controls=tr.inputs).safe, where
        # Bookkeeping consistent with the states.
        assert tr.min_barrier == pytest.approx(float(barriers.min_value(p).min()), abs=1e-12), where
        if tolerance is not None and tr.status == SteerStatus.REACHED:
            assert tr.error <= tolerance, where


# --------------------------------------------------------------------------- problems


@dataclass(frozen=True)
class Problem:
    scene: Scene
    starts: FloatArray
    targets: FloatArray
    dt: float
    gains: ClassKGains
    backend: str
    native: bool


def _random_free_point(geo: Geometry, scene: Scene, rng: np.random.Generator) -> FloatArray | None:
    for _ in range(200):
        p = rng.uniform(0.0, 6.0, size=(1, 2))
        if geo.outside_all(p)[0] and scene.is_free(p)[0]:
            return p[0]
    return None


def _near_boundary_point(geo: Geometry, scene: Scene, rng: np.random.Generator) -> FloatArray | None:
    """A free point a hair (1e-9 .. 1e-3 relative) outside a random obstacle's boundary."""
    for _ in range(50):
        k = int(rng.integers(len(geo.a)))
        phi = rng.uniform(-np.pi, np.pi)
        scale = 1.0 + 10.0 ** rng.uniform(-9.0, -3.0)
        lx, ly = geo.a[k] * np.cos(phi) * scale, geo.b[k] * np.sin(phi) * scale
        c, s = geo.cos[k], geo.sin[k]
        p = geo.centers[k] + np.array([c * lx - s * ly, s * lx + c * ly])
        pp = p[None, :]
        if geo.outside_all(pp)[0] and geo.in_bounds(pp)[0] and scene.is_free(pp)[0]:
            return p
    return None


def _random_state(robot: Robot, xy: FloatArray, rng: np.random.Generator, *, at_rest: bool = False) -> FloatArray:
    q = np.zeros(robot.state_dim)
    q[:2] = xy
    if isinstance(robot, Unicycle):
        q[2] = rng.uniform(-np.pi, np.pi)
    elif isinstance(robot, DoubleIntegrator) and not at_rest:
        q[2:] = rng.uniform(-robot.v_max, robot.v_max, size=2)
    return q


obstacles = st.one_of(
    st.builds(
        Ellipse.circle,
        st.tuples(st.floats(0.5, 5.5), st.floats(0.5, 5.5)),
        st.floats(0.1, 1.2),
    ),
    st.builds(
        Ellipse.ellipse,
        st.tuples(st.floats(0.5, 5.5), st.floats(0.5, 5.5)),
        st.tuples(st.floats(0.1, 1.5), st.floats(0.05, 1.0)),
        st.floats(-180.0, 180.0),
    ),
)


@st.composite
def problems(draw: st.DrawFn, robot: Robot) -> Problem:
    """A random scene and a small batch of (start, target) pairs for ``robot``."""
    scene = Scene(
        bounds=BOX,
        obstacles=tuple(draw(st.lists(obstacles, min_size=1, max_size=5))),
        robot_radius=draw(st.floats(0.0, 0.5)),
        start=(0.0, 0.0),
        goal=(6.0, 6.0),
        goal_radius=0.5,
    )
    dt = draw(st.sampled_from([0.05, 0.1]))
    # Aggressive gains make the robot skim obstacles, which is what the gate is for.
    alpha1 = draw(st.floats(0.5, 1.0 / dt))
    alpha2 = draw(st.floats(0.5, 5.0))
    # The native core (daqp) for half the problems; the numpy reference with daqp and with proxqp for the rest.
    backend, native = draw(st.sampled_from([("daqp", True), ("daqp", True), ("daqp", False), ("proxqp", False)]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    geo = Geometry.of(scene)
    starts, targets = [], []
    for j in range(6):
        p = _near_boundary_point(geo, scene, rng) if j < 2 else _random_free_point(geo, scene, rng)
        if p is None:
            continue
        starts.append(_random_state(robot, p, rng))
        if j % 3 == 2:
            # Target inside (the centre of) an obstacle.
            t_xy = geo.centers[int(rng.integers(len(geo.a)))]
        elif j % 3 == 1:
            t_xy = p + rng.uniform(-1.5, 1.5, size=2)  # nearby
        else:
            t_xy = rng.uniform(0.0, 6.0, size=2)  # anywhere, possibly far
        targets.append(_random_state(robot, t_xy, rng, at_rest=bool(rng.integers(2))))
    if not starts:  # an obstacle-filled box; use one free corner-ish point if any
        p = np.array([0.0, 0.0])
        starts.append(_random_state(robot, p, rng))
        targets.append(_random_state(robot, np.array([3.0, 3.0]), rng))
    return Problem(scene, np.array(starts), np.array(targets), dt, ClassKGains(alpha1, alpha2), backend, native)


def _steer(robot: Robot, kind: str, pb: Problem) -> tuple[SteeringResult, float | None]:
    barriers = pb.scene.barriers()
    common = {"dt": pb.dt, "gains": pb.gains, "backend": pb.backend, "native": pb.native}
    if kind == "exploratory":
        planner = ExploratorySteering(robot, barriers, max_steps=200, **common)
        return planner.steer(pb.starts, pb.targets), None
    planner = ExactSteering(robot, barriers, max_steps=150, **common)
    return planner.steer(pb.starts, pb.targets), planner.tolerance


def _free_starts(pb: Problem, robot: Robot) -> tuple[FloatArray, FloatArray]:
    """Rows whose start is free (the fallback start of a crowded box may not be)."""
    ok = pb.scene.is_free(robot.position(pb.starts)) & Geometry.of(pb.scene).outside_all(robot.position(pb.starts))
    return pb.starts[ok], pb.targets[ok]


# --------------------------------------------------------------------------- the contract


def _contract_test(robot_name: str, kind: str):  # type: ignore[no-untyped-def]
    robot = make_robot(robot_name)

    # max_examples comes from the hypothesis profile (tests/conftest.py).
    @given(pb=problems(robot))
    def test(pb: Problem) -> None:
        starts, targets = _free_starts(pb, robot)
        if not len(starts):
            return
        pb = Problem(pb.scene, starts, targets, pb.dt, pb.gains, pb.backend, pb.native)
        res, tol = _steer(robot, kind, pb)
        check_result(robot, pb.scene, pb.starts, pb.targets, res, tol)

    test.__name__ = f"test_safety_contract_{robot_name.replace('-', '_')}_{kind}"
    return test


for _name in ROBOT_NAMES:
    for _kind in STEERINGS:
        _t = _contract_test(_name, _kind)
        globals()[_t.__name__] = _t
del _name, _kind, _t


# --------------------------------------------------------------------------- targeted cases


def _tight_scene() -> Scene:
    """Two ellipses leaving a narrow gap, and a circle against the bound."""
    return Scene(
        bounds=BOX,
        obstacles=(
            Ellipse.ellipse((2.0, 3.0), (1.5, 0.3), 80.0),
            Ellipse.ellipse((3.2, 3.0), (1.5, 0.3), 100.0),
            Ellipse.circle((5.4, 1.0), 0.5),
        ),
        robot_radius=0.1,
        start=(0.0, 0.0),
        goal=(6.0, 6.0),
        goal_radius=0.5,
    )


@pytest.mark.parametrize("kind", list(STEERINGS))
@pytest.mark.parametrize("robot_name", ROBOT_NAMES)
def test_starts_hugging_obstacles_head_first(robot_name: str, kind: str) -> None:
    """Starts 1e-9..1e-4 outside an obstacle, targets straight through it."""
    robot = make_robot(robot_name)
    scene = _tight_scene()
    geo = Geometry.of(scene)
    rng = np.random.default_rng(40)
    starts, targets = [], []
    for scale in (1e-9, 1e-7, 1e-6, 1e-5, 1e-4):
        for k in range(len(geo.a)):
            phi = rng.uniform(-np.pi, np.pi)
            lx, ly = geo.a[k] * np.cos(phi) * (1 + scale), geo.b[k] * np.sin(phi) * (1 + scale)
            c, s = geo.cos[k], geo.sin[k]
            p = geo.centers[k] + np.array([c * lx - s * ly, s * lx + c * ly])
            if not (scene.is_free(p[None])[0] and geo.outside_all(p[None])[0]):
                continue
            q = np.zeros(robot.state_dim)
            q[:2] = p
            through = 2.0 * geo.centers[k] - p  # the far side, through the obstacle
            t = np.zeros(robot.state_dim)
            t[:2] = np.clip(through, 0.0, 6.0)
            if isinstance(robot, Unicycle):
                q[2] = np.arctan2(*(geo.centers[k] - p)[::-1])  # facing the obstacle
                t[2] = q[2]
            elif isinstance(robot, DoubleIntegrator):
                direction = (geo.centers[k] - p) / np.linalg.norm(geo.centers[k] - p)
                q[2:] = np.clip(0.3 * direction, -robot.v_max, robot.v_max)  # moving towards it
            starts.append(q)
            targets.append(t)
    assert len(starts) >= 10
    starts_a, targets_a = np.array(starts), np.array(targets)
    cls = STEERINGS[kind]
    planner = cls(robot, scene.barriers(), gains=ClassKGains(alpha1=10.0, alpha2=5.0), max_steps=150)
    res = planner.steer(starts_a, targets_a)
    check_result(robot, scene, starts_a, targets_a, res, getattr(planner, "tolerance", None))
    # Nobody reached a target inside an obstacle.
    assert not np.any(res.status == SteerStatus.REACHED)


@pytest.mark.parametrize("kind", list(STEERINGS))
@pytest.mark.parametrize("robot_name", ROBOT_NAMES)
def test_targets_inside_obstacles_are_never_reached(robot_name: str, kind: str) -> None:
    robot = make_robot(robot_name)
    scene = _tight_scene()
    geo = Geometry.of(scene)
    rng = np.random.default_rng(41)
    starts = []
    while len(starts) < 12:
        p = rng.uniform(0.0, 6.0, size=2)
        if scene.is_free(p[None])[0] and geo.outside_all(p[None])[0]:
            starts.append(_random_state(robot, p, rng, at_rest=True))
    starts_a = np.array(starts)
    targets_a = np.zeros_like(starts_a)
    targets_a[:, :2] = geo.centers[np.arange(12) % len(geo.a)]
    planner = STEERINGS[kind](robot, scene.barriers(), max_steps=200)
    res = planner.steer(starts_a, targets_a)
    check_result(robot, scene, starts_a, targets_a, res, getattr(planner, "tolerance", None))
    assert not np.any(res.status == SteerStatus.REACHED)
    # The end points are outside the obstacle, so the position error stays positive.
    ends = robot.position(res.end_states)
    assert np.all(np.linalg.norm(ends - targets_a[:, :2], axis=1) > 0.0)


@pytest.mark.parametrize("robot_name", ROBOT_NAMES)
def test_safe_step_respects_the_contract(robot_name: str) -> None:
    """The one-step API used by planners: accepted steps are free, refused ones stay put."""
    robot = make_robot(robot_name)
    scene = _tight_scene()
    geo = Geometry.of(scene)
    rng = np.random.default_rng(42)
    starts = []
    while len(starts) < 200:
        p = rng.uniform(0.0, 6.0, size=2)
        if scene.is_free(p[None])[0] and geo.outside_all(p[None])[0]:
            starts.append(_random_state(robot, p, rng))
    q = np.array(starts)
    steer = ExploratorySteering(robot, scene.barriers(), gains=ClassKGains(alpha1=10.0, alpha2=5.0))
    for _ in range(20):
        u_ref = rng.normal(scale=3.0, size=(len(q), robot.control_dim))
        q_next, w, status = steer.safe_step(q, u_ref)
        acc = status == SteerStatus.RUNNING
        assert np.all(np.isin(status, [SteerStatus.RUNNING, SteerStatus.INFEASIBLE, SteerStatus.UNSAFE_STEP]))
        np.testing.assert_array_equal(q_next[~acc], q[~acc])
        np.testing.assert_array_equal(w[~acc], 0.0)
        assert np.all(w >= robot.input_low) and np.all(w <= robot.input_high)
        p0, p1 = robot.position(q[acc]), robot.position(q_next[acc])
        assert np.all(geo.segments_free(p0, p1))
        assert np.all(scene.is_free(p1))
        if isinstance(robot, DoubleIntegrator):
            assert np.all(np.abs(q_next[:, 2:]) <= robot.v_max)
        q = q_next


def test_double_integrator_driven_path_between_samples() -> None:
    """One accepted safe_step whose continuous motion enters the obstacle (found by hypothesis)."""
    scene = Scene(
        bounds=BOX,
        obstacles=(Ellipse.ellipse((5.5, 1.0), (0.5, 0.28125), 51.0),),
        robot_radius=0.0,
        start=(0.0, 0.0),
        goal=(6.0, 6.0),
        goal_radius=0.5,
    )
    robot = make_robot("double-integrator")
    steer = ExploratorySteering(robot, scene.barriers(), dt=0.05, gains=ClassKGains(alpha1=17.0, alpha2=3.0))
    q = np.array([[5.28119418132045, 1.1767088338670024, 0.007835095022916773, 0.009629488881241481]])
    u_ref = np.array([[-0.7931450524265053, -0.9795265500608034]])
    q_next, w, status = steer.safe_step(q, u_ref)
    geo = Geometry.of(scene)
    # The gate checks the tube around the chord that contains the parabola
    # (Robot.chord_deviation): either the step is refused (the trajectory
    # ends at q) or its driven motion is free, not just its chord.
    assert status[0] in (SteerStatus.RUNNING, SteerStatus.UNSAFE_STEP, SteerStatus.INFEASIBLE)
    if status[0] == SteerStatus.RUNNING:
        assert geo.segments_free(robot.position(q), robot.position(q_next))[0]
        check_driven_path(robot, geo, np.vstack([q, q_next]), w, np.array([steer.dt]), "accepted step")
    else:
        np.testing.assert_array_equal(q_next, q)


@pytest.mark.parametrize("native", [False, True], ids=["numpy", "core"])
@pytest.mark.parametrize("robot_name", ["unicycle", "single-integrator", "double-integrator"])
def test_pressing_against_an_obstacle_stays_above_the_strict_floor(robot_name: str, native: bool) -> None:
    """Sixty chained runs straight at a disc: the CBF lets h decay geometrically.

    Before the floor the unicycle ended at h = 1.6e-14 here (and a soak path
    at 2.2e-16, which verify_path's own arithmetic puts on the boundary);
    every state must stay above STRICT_FLOOR, and the verifier must agree.
    """
    scene = Scene(
        bounds=((0.0, 10.0), (0.0, 10.0)),
        obstacles=(Ellipse.circle((5.0, 5.0), 1.0),),
        robot_radius=0.0,
        start=(1.0, 1.0),
        goal=(9.0, 9.0),
        goal_radius=0.5,
    )
    robot = make_robot(robot_name)
    steer = ExploratorySteering(robot, scene.barriers(), native=native)
    q = np.zeros((1, robot.state_dim))
    q[0, :2] = (3.0, 5.0)
    states = [q[0]]
    for k in range(60):
        target = q.copy()
        target[0, :2] = (6.5, 5.0 + 0.01 * (k % 3))
        res = steer.steer(q, target)
        n = int(res.num_states[0])
        states.extend(res.states[0, 1:n])
        q = res.states[0, n - 1 : n].copy()
    path = np.array(states)
    assert scene.min_barrier(path[:, :2]).min() > STRICT_FLOOR
    assert verify_path(path, scene, robot).safe
