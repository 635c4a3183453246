"""Tests of the cross-entropy sampler (cbf_ompl.planning: cross_entropy, its estimator, density and KL)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from cbf_ompl.exceptions import ParameterError
from cbf_ompl.planning.cross_entropy import CrossEntropySampler, install, installed_samplers
from cbf_ompl.planning.cross_entropy_estimator import elite_indices
from cbf_ompl.planning.density import CrossEntropyDensity, discretize_trajectory, kde_weights
from cbf_ompl.robots import make_robot

BOUNDS = np.array([[0.0, 10.0], [0.0, 6.0]])


def _si(robot_name: str = "unicycle", bounds: np.ndarray = BOUNDS) -> tuple[object, object]:
    robot = make_robot(robot_name)
    si = ob.SpaceInformation(robot.make_state_space(bounds))
    return si, robot


def _line(y: float, n: int = 3, length: float = 8.0, num: int = 60) -> np.ndarray:
    """A straight trajectory at height y from x=1 to x=1+length (zero yaw/velocity)."""
    q = np.zeros((num, n))
    q[:, 0] = np.linspace(1.0, 1.0 + length, num)
    q[:, 1] = y
    return q


# ---------------------------------------------------------------- pure-numpy parts
def test_weights_match_formula_for_hand_made_set() -> None:
    si, robot = _si()
    s = CrossEntropySampler(si, robot, seed=0, rho=1.0, points_per_trajectory=2, n_v=3)
    costs = [2.0, 3.0, 5.0]
    for y, c in zip((1.0, 2.0, 3.0), costs):
        s.add_goal_trajectory(_line(y), c)
    assert s.adaptations == 1
    h = s.history[0]
    point_costs = np.repeat(costs, 2)  # each trajectory gives e=2 points with its cost
    raw = 1.0 - point_costs / point_costs.sum()  # sum = 20
    expected = raw / raw.sum()
    np.testing.assert_allclose(h.weights, expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(expected[0], (1 - 2 / 20) / 5)
    # The e=2 points are the two ends of each trajectory.
    np.testing.assert_allclose(h.points[:2, :2], [[1.0, 1.0], [9.0, 1.0]])


def test_single_point_weight_is_one() -> None:
    np.testing.assert_array_equal(kde_weights([4.0]), [1.0])
    np.testing.assert_allclose(kde_weights([0.0, 0.0]), [0.5, 0.5])


def test_rho_quantile_elite_selection() -> None:
    costs = np.array([5.0, 1.0, 4.0, 2.0, 3.0, 9.0, 8.0, 7.0, 6.0, 10.0])
    np.testing.assert_array_equal(elite_indices(costs, 0.1), [1])
    np.testing.assert_array_equal(elite_indices(costs, 0.3), [1, 3, 4])
    np.testing.assert_array_equal(elite_indices(costs, 1.0), np.arange(10))
    # Few trajectories: at least the best one is elite.
    np.testing.assert_array_equal(elite_indices([3.0, 2.0, 4.0], 0.01), [1])
    # Through the sampler: rho=0.4 of five trajectories keeps the two cheapest.
    si, robot = _si()
    s = CrossEntropySampler(si, robot, seed=0, rho=0.4, points_per_trajectory=4, n_v=5)
    for y, c in zip((1.0, 2.0, 3.0, 4.0, 5.0), (30.0, 10.0, 50.0, 20.0, 40.0)):
        s.add_goal_trajectory(_line(y), c)
    h = s.history[0]
    assert h.num_elite == 2 and h.gamma == 20.0
    assert sorted(set(np.round(h.points[:, 1], 9))) == [2.0, 4.0]


def test_discretisation_even_in_arc_length() -> None:
    # An L-shaped path, unevenly sampled: 4 m along x, then 4 m along y.
    q = np.array([[0.0, 0.0], [0.5, 0.0], [4.0, 0.0], [4.0, 4.0]])
    pts = discretize_trajectory(q, 5)
    np.testing.assert_allclose(pts, [[0, 0], [2, 0], [4, 0], [4, 2], [4, 4]])
    # Angles interpolate along the shorter arc.
    qa = np.array([[0.0, 0.0, 3.0], [1.0, 0.0, -3.0]])
    mid = discretize_trajectory(qa, 3, angle_indices=(2,))[1, 2]
    assert abs(abs(mid) - math.pi) < 1e-9


def test_kl_identical_estimates_near_zero_and_different_large() -> None:
    rng = np.random.default_rng(3)
    pts = np.column_stack([np.linspace(1, 9, 20), np.full(20, 2.0), np.zeros(20)])
    w = np.full(20, 1 / 20)
    bw = np.full(3, 0.5)
    g1 = CrossEntropyDensity(pts, w, bw, (2,))
    g2 = CrossEntropyDensity(pts.copy(), w.copy(), bw, (2,))
    assert abs(g1.kl_from(g2, rng, 500)) < 0.02
    moved = pts.copy()
    moved[:, 1] = 4.0
    g3 = CrossEntropyDensity(moved, w, bw, (2,))
    assert g3.kl_from(g1, rng, 500) > 0.1
    # For two single Gaussians the KL is analytic: |dmu|^2 / (2 sigma^2) = 8.
    a = CrossEntropyDensity(pts[:1], [1.0], bw, (2,))
    b = CrossEntropyDensity(moved[:1], [1.0], bw, (2,))
    assert b.kl_from(a, rng, 2000) == pytest.approx(8.0, rel=0.1)


def test_kl_through_sampler_and_convergence_freezes() -> None:
    si, robot = _si()
    s = CrossEntropySampler(si, robot, seed=1, rho=0.1, n_v=2, kl_threshold=0.1)
    # First estimate: best trajectory at y=1.
    s.add_goal_trajectory(_line(1.0), 10.0)
    s.add_goal_trajectory(_line(5.0), 20.0)
    assert s.adaptations == 1 and s.last_kl is None and not s.converged
    # A much better trajectory elsewhere: the estimate moves, KL is large.
    s.add_goal_trajectory(_line(4.0), 5.0)
    s.add_goal_trajectory(_line(3.0), 30.0)
    assert s.adaptations == 2 and s.last_kl > 0.1 and not s.converged
    # Worse trajectories leave the elite set unchanged: KL ~ 0 -> converged.
    s.add_goal_trajectory(_line(2.0), 40.0)
    s.add_goal_trajectory(_line(5.5), 50.0)
    assert s.adaptations == 3 and abs(s.last_kl) < 0.02 and s.converged
    frozen = s.estimator.estimate
    # Frozen: new (even better) trajectories are counted but change nothing.
    for y in (0.5, 1.5, 2.5, 3.5):
        s.add_goal_trajectory(_line(y), 1.0)
    assert s.num_goal_trajectories == 10
    assert s.adaptations == 3 and len(s.history) == 3 and s.estimator.estimate is frozen
    # Sampling continues from the frozen estimate (around y = 4): half the
    # draws come from it, so far more than the uniform 50% land in |y - 4| < 1.5.
    x = s.sample_array(1000)
    assert (np.abs(x[:, 1] - 4.0) < 1.5).mean() > 0.65


def test_without_freeze_the_estimate_keeps_following_the_elite_set() -> None:
    # The same sequence as above: KL ~ 0 at the third estimate is recorded,
    # but with freeze=False it does not freeze; a better trajectory moves it.
    si, robot = _si()
    s = CrossEntropySampler(si, robot, seed=1, rho=0.1, n_v=2, kl_threshold=0.1, freeze=False)
    for y, c in ((1.0, 10.0), (5.0, 20.0), (4.0, 5.0), (3.0, 30.0), (2.0, 40.0), (5.5, 50.0)):
        s.add_goal_trajectory(_line(y), c)
    assert s.adaptations == 3 and abs(s.last_kl) < 0.02 and not s.converged
    before = s.estimator.estimate
    s.add_goal_trajectory(_line(1.0), 1.0)
    s.add_goal_trajectory(_line(2.0), 60.0)
    assert s.adaptations == 4 and s.estimator.estimate is not before and not s.converged
    x = s.sample_array(1000)
    assert (np.abs(x[:, 1] - 1.0) < 1.0).mean() > 0.4
    # The diagnostic KL is evaluated at estimates 2, 3, 5, 9, ... only; last_kl keeps the last one.
    for k in range(12):
        s.add_goal_trajectory(_line(0.5 + 0.1 * k), 70.0 + k)
    evaluated = [j + 1 for j, a in enumerate(s.history) if a.kl is not None]
    assert evaluated == [2, 3, 5, 9] and s.adaptations == 10
    assert s.last_kl == s.history[8].kl


def test_skipping_the_diagnostic_kl_keeps_the_random_stream() -> None:
    # Two estimators that differ only in evaluating every KL (freeze=True with
    # an unreachable threshold) or a few (freeze=False) draw the same samples.
    from cbf_ompl.planning.cross_entropy_estimator import CrossEntropyEstimator

    def run(freeze: bool) -> np.ndarray:
        est = CrossEntropyEstimator(
            BOUNDS[:, 0].tolist() + [-math.pi], BOUNDS[:, 1].tolist() + [math.pi], (2,),
            np.random.default_rng(5), n_v=1, freeze=freeze, kl_threshold=1e-300,
        )
        for k in range(9):
            est.add(_line(1.0 + 0.4 * k), 10.0 - k)  # each one the new best: the estimate moves, KL > 0
        return est.sample(50)[0]

    assert np.array_equal(run(True), run(False))


def test_history_keeps_arrays_of_the_first_estimates_only() -> None:
    from cbf_ompl.planning.cross_entropy_estimator import CrossEntropyEstimator

    est = CrossEntropyEstimator(
        BOUNDS[:, 0].tolist() + [-math.pi], BOUNDS[:, 1].tolist() + [math.pi], (2,),
        np.random.default_rng(0), n_v=1, freeze=False, history_arrays=4,
    )
    for k in range(12):
        est.add(_line(1.0 + 0.3 * k), 10.0 + k)
    assert len(est.history) == 12 and not est.converged
    assert [len(a.points) > 0 for a in est.history] == [True] * 4 + [False] * 8
    for a in est.history[4:]:
        assert a.points.shape == (0, 3) and a.weights.shape == (0,) and a.num_elite >= 1
    # Scalars are still recorded for every estimate.
    assert [a.num_goal_trajectories for a in est.history] == list(range(1, 13))
    with pytest.raises(ParameterError, match="history_arrays"):
        CrossEntropyEstimator([0.0, 0.0], [1.0, 1.0], (), np.random.default_rng(0), history_arrays=-1)


def test_planner_sampler_freeze_and_density_share_reach_the_sampler() -> None:
    from cbf_ompl import load_scene
    from cbf_ompl.planning.planner import CBFRRTstar
    from cbf_ompl.ompl_edge.setups import make_geometric_setup

    scene, robot = load_scene("empty"), make_robot("unicycle")
    ss = make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, adaptive=True)
    assert planner.sampler_freeze is False and planner.sampler_density_probability == 0.3
    ss.setPlanner(planner)
    ss.setup()
    est = planner.sampler.estimator
    assert est.freeze is False and est.density_probability == 0.3
    # A sampler_ parameter drops the sampler; the planner's setup() makes a new one.
    planner.sampler_freeze = True
    planner.setup()
    assert planner.sampler.estimator.freeze is True
    # Algorithm 2 read literally always freezes.
    planner.sampler_freeze = False
    planner.sampler_mode = "literal"
    planner.setup()
    assert planner.sampler.estimator.freeze is True


def test_density_only_samples_near_elite_points() -> None:
    si, robot = _si()
    sigma = 0.3
    s = CrossEntropySampler(si, robot, seed=2, bandwidth=sigma, density_probability=1.0, n_v=1)
    s.add_goal_trajectory(_line(3.0), 7.0)
    x = s.sample_array(2000)
    pts = s.history[0].points
    d = x[:, None, :] - pts[None, :, :]
    d[..., 2] = np.mod(d[..., 2] + math.pi, 2 * math.pi) - math.pi
    near = np.min(np.linalg.norm(d, axis=2), axis=1) <= 3 * sigma
    assert near.mean() >= 0.9
    # Uniform sampling would not do that: the band is ~20% of the area.
    u = CrossEntropySampler(si, robot, seed=2, bandwidth=sigma).sample_array(2000)
    du = np.min(np.linalg.norm(u[:, None, :2] - pts[None, :, :2], axis=2), axis=1)
    assert (du <= 3 * sigma).mean() < 0.5
    # density() peaks on the trajectory.
    assert s.density(np.array([[5.0, 3.0, 0.0]]))[0] > 100 * s.density(np.array([[5.0, 0.5, 0.0]]))[0]


def test_yaw_wraps_and_samples_stay_in_bounds() -> None:
    si, robot = _si()
    s = CrossEntropySampler(si, robot, seed=4, bandwidth=[0.5, 0.5, 1.0], density_probability=0.7, n_v=1)
    q = _line(0.2)  # hugging the lower bound, heading ~pi: many draws leave the box / wrap
    q[:, 2] = math.pi - 0.05
    s.add_goal_trajectory(q, 3.0)
    x = s.sample_array(3000)
    assert np.all(x[:, 2] >= -math.pi) and np.all(x[:, 2] < math.pi)
    assert (x[:, 2] < 0).mean() > 0.1  # draws did cross the wrap
    assert np.all((x[:, 0] >= 0) & (x[:, 0] <= 10) & (x[:, 1] >= 0) & (x[:, 1] <= 6))
    st = si.allocState()
    for _ in range(200):
        assert s.sample(st)
        v = robot.state_from_ompl(st)
        assert 0 <= v[0] <= 10 and 0 <= v[1] <= 6 and -math.pi <= v[2] < math.pi


def test_double_integrator_velocity_bounds() -> None:
    si, robot = _si("double-integrator")
    s = CrossEntropySampler(si, robot, seed=5, density_probability=1.0, n_v=1)
    q = _line(2.0, n=4)
    q[:, 2] = 0.95  # near v_max = 1
    s.add_goal_trajectory(q, 5.0)
    x = s.sample_array(1000)
    assert np.all(np.abs(x[:, 2:]) <= 1.0)


def test_sample_near_within_distance() -> None:
    si, robot = _si()
    s = CrossEntropySampler(si, robot, seed=6)
    near, st = si.allocState(), si.allocState()
    robot.state_to_ompl(np.array([0.1, 5.9, 3.1]), near)  # corner and yaw near the wrap
    for d in (0.05, 0.5, 2.0):
        for _ in range(100):
            assert s.sampleNear(st, near, d)
            assert si.distance(near, st) <= d + 1e-9
            v = robot.state_from_ompl(st)
            assert 0 <= v[0] <= 10 and 0 <= v[1] <= 6 and -math.pi <= v[2] < math.pi
    x = s.estimator.sample_near(np.array([5.0, 3.0, 0.0]), 0.7, 500)
    assert np.all(np.linalg.norm(x - [5.0, 3.0, 0.0], axis=1) <= 0.7 + 1e-12)


def test_validity_callback_rejects_blocked_region() -> None:
    si, robot = _si()
    s = CrossEntropySampler(si, robot, seed=7, validity=lambda q: q[:, 0] > 5.0)
    assert np.all(s.sample_array(500)[:, 0] > 5.0)


def test_seeded_determinism_and_ompl_seed() -> None:
    si, robot = _si()

    def run(sampler: CrossEntropySampler) -> np.ndarray:
        for y, c in zip((1.0, 2.0, 3.0, 4.0, 5.0), (5.0, 4.0, 3.0, 2.0, 1.0)):
            sampler.add_goal_trajectory(_line(y), c)
        return sampler.sample_array(100)

    a = run(CrossEntropySampler(si, robot, seed=11))
    b = run(CrossEntropySampler(si, robot, seed=11))
    c = run(CrossEntropySampler(si, robot, seed=12))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)  # re-seeding logs "already started"; it still resets the seed sequence
    try:
        ou.RNG.setSeed(42)
        s1 = CrossEntropySampler(si, robot)
        ou.RNG.setSeed(42)
        s2 = CrossEntropySampler(si, robot)
    finally:
        ou.setLogLevel(level)
    assert s1.seed == s2.seed
    np.testing.assert_array_equal(run(s1), run(s2))


def test_literal_mode_samples_density_only_on_reestimate_calls() -> None:
    si, robot = _si()
    s = CrossEntropySampler(si, robot, seed=8, mode="literal", n_v=2, rho=1.0, kl_threshold=1e-9)
    for y in (1.0, 2.0):
        s.add_goal_trajectory(_line(y), 3.0)
    assert s.adaptations == 0  # literal: estimated on the next Sample call
    x, used = s.estimator.sample(5)
    assert s.adaptations == 1 and used.tolist() == [True, False, False, False, False]
    x, used = s.estimator.sample(50)
    assert not used.any() and s.adaptations == 1
    s.add_goal_trajectory(_line(4.0), 1.0)
    assert not s.estimator.sample(20)[1].any()  # |G| = 3: not a multiple of n_v
    s.add_goal_trajectory(_line(5.0), 1.0)
    assert s.estimator.sample(3)[1].tolist() == [True, False, False]
    assert s.adaptations == 2 and not s.converged
    # Once converged, literal mode samples only the frozen estimate.
    s.estimator.converged = True
    assert s.estimator.sample(30)[1].all()


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("rho", 0.0),
        ("rho", 1.5),
        ("bandwidth", 0.0),
        ("bandwidth", -1.0),
        ("bandwidth", [0.5, 0.5]),
        ("n_v", 0),
        ("points_per_trajectory", 0),
        ("kl_threshold", 0.0),
        ("kl_samples", 0),
        ("density_probability", 1.1),
        ("mode", "sometimes"),
        ("seed", -3),
        ("validity", 3),
        ("freeze", "no"),
    ],
)
def test_invalid_parameters_raise(field: str, value: object) -> None:
    si, robot = _si()
    with pytest.raises(ParameterError) as info:
        CrossEntropySampler(si, robot, **{field: value})
    assert info.value.field == field


def test_invalid_trajectory_raises() -> None:
    si, robot = _si()
    s = CrossEntropySampler(si, robot, seed=0)
    with pytest.raises(ParameterError, match="states"):
        s.add_goal_trajectory(np.zeros((5, 2)), 1.0)
    with pytest.raises(ParameterError, match="cost"):
        s.add_goal_trajectory(np.zeros((5, 3)), -1.0)


def test_prm_with_installed_sampler_solves() -> None:
    robot = make_robot("single-integrator")
    space = robot.make_state_space(np.array([[0.0, 10.0], [0.0, 10.0]]))
    ss = og.SimpleSetup(space)
    # A wall at x in [4, 6] with a gap at y > 8.
    ss.setStateValidityChecker(lambda s: not (4.0 <= s[0] <= 6.0 and s[1] < 8.0))
    si = ss.getSpaceInformation()
    start, goal = si.allocState(), si.allocState()
    start[0], start[1] = 1.0, 1.0
    goal[0], goal[1] = 9.0, 1.0
    ss.setStartAndGoalStates(start, goal, 0.5)  # a C++ GoalState: no Python in PRM's helper thread
    install(si, robot, seed=3)
    ss.setPlanner(og.PRM(si))
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_WARN)
    try:
        solved = ss.solve(1.0)
    finally:
        ou.setLogLevel(level)
    assert solved
    samplers = installed_samplers(si)
    assert samplers and all(isinstance(x, CrossEntropySampler) for x in samplers)
    # PRM really drew from it (how many draws it needs before the path exists
    # depends on its timing thread, so any positive count).
    assert sum(x.ompl_calls for x in samplers) > 0
    assert isinstance(si.allocValidStateSampler(), CrossEntropySampler)
    path = ss.getSolutionPath()
    assert path.getStateCount() >= 2
    with pytest.raises(ParameterError):
        install(si, robot, rho=2.0)
