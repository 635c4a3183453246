"""The core's cross-entropy sampler (plan/cross_entropy.hpp) against the numpy reference (density, kl, the estimator).

Tolerances: the deterministic parts (discretisation, weights, elite set, the
fit, densities, the grid divergence) agree to 1e-12 relative (1e-9 for sums
over a grid, whose order differs); the draws follow the numpy law, checked by
moments and two-sample Kolmogorov-Smirnov tests with fixed seeds at a 1e-3
level (each fails for a wrong component choice or bandwidth).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cbf_ompl.native import _core
from cbf_ompl.planning.cross_entropy_estimator import CrossEntropyEstimator, elite_indices
from cbf_ompl.planning.density import CrossEntropyDensity, discretize_trajectory, kde_weights
from cbf_ompl.planning.kl import grid_kl
from cbf_ompl.planning.native_cross_entropy import NativeCrossEntropy

T = _core._testing
LOW = np.array([0.0, 0.0, -math.pi])
HIGH = np.array([10.0, 6.0, math.pi])


def _trajectory(rng: np.random.Generator, n_states: int = 40) -> np.ndarray:
    """A wandering unicycle-like trajectory (x, y, yaw) inside LOW..HIGH, yaw crossing +-pi."""
    steps = rng.normal(0.0, 0.15, size=(n_states, 2))
    xy = np.clip(np.array([1.0, 3.0]) + np.cumsum(steps, axis=0), 0.2, 5.8)
    yaw = np.mod(np.cumsum(rng.normal(0.0, 0.6, n_states)) + 3.0 + math.pi, 2 * math.pi) - math.pi
    return np.column_stack([xy, yaw])


def _ks(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sample Kolmogorov-Smirnov statistic."""
    a, b = np.sort(a), np.sort(b)
    grid = np.concatenate([a, b])
    return float(np.max(np.abs(np.searchsorted(a, grid, side="right") / len(a)
                               - np.searchsorted(b, grid, side="right") / len(b))))


def _ks_critical(n: int, m: int, alpha: float = 1e-3) -> float:
    return math.sqrt(-0.5 * math.log(alpha / 2.0)) * math.sqrt((n + m) / (n * m))


# ---------------------------------------------------------------- building blocks
@pytest.mark.parametrize("e", [1, 2, 7, 20])
def test_discretize_matches_numpy(e: int) -> None:
    rng = np.random.default_rng(e)
    for q in (_trajectory(rng), _trajectory(rng, 2), _trajectory(rng, 1), np.repeat(_trajectory(rng, 1), 5, axis=0)):
        ref = discretize_trajectory(q, e, (2,), 2)
        got = T.ce_discretize(np.ascontiguousarray(q), e, [2], 2)
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_weights_and_elite_set_match_numpy() -> None:
    rng = np.random.default_rng(1)
    for k in (1, 2, 5, 30, 31, 100):
        costs = rng.uniform(15.0, 30.0, k)
        costs[k // 2] = costs[0]  # a tie at the quantile
        np.testing.assert_allclose(T.ce_kde_weights(costs.tolist()), kde_weights(costs), rtol=1e-12)
        for rho in (0.07, 0.1, 0.3, 1.0 / 3.0, 1.0):
            # 100 * 0.07 = 7.000000000000001: numpy's rounding picks the 8th cheapest; so must the core.
            assert T.ce_elite_indices(costs.tolist(), rho) == elite_indices(costs, rho).tolist()
    assert len(elite_indices(np.arange(100.0), 0.07)) == len(T.ce_elite_indices(list(np.arange(100.0)), 0.07)) == 8
    assert T.ce_kde_weights([0.0, 0.0]) == [0.5, 0.5]


def _kde(rng: np.random.Generator, m: int = 12) -> tuple[CrossEntropyDensity, object]:
    pts = np.column_stack([rng.uniform(1, 9, m), rng.uniform(1, 5, m), rng.uniform(-math.pi, math.pi, m)])
    w = rng.uniform(0.0, 1.0, m) ** 3
    w /= w.sum()
    bw = np.array([0.4, 0.7, 0.3])
    return CrossEntropyDensity(pts, w, bw, (2,)), T.Kde(pts, w, bw, [2])


def test_log_density_and_marginal_match_numpy() -> None:
    rng = np.random.default_rng(2)
    ref, kde = _kde(rng)
    x = np.column_stack([rng.uniform(-2, 12, 300), rng.uniform(-2, 8, 300), rng.uniform(-4, 4, 300)])
    x[0] = [50.0, 50.0, 0.0]  # far away: log-sum-exp must not give -inf
    np.testing.assert_allclose(kde.log_density(x), ref.log_density(x), rtol=1e-12)
    assert np.isfinite(kde.log_density(x[:1]))[0]
    np.testing.assert_allclose(kde.log_density(np.ascontiguousarray(x[:, :2]), 2),
                               ref.marginal((0, 1)).log_density(x[:, :2]), rtol=1e-12)


def test_grid_kl_matches_numpy() -> None:
    rng = np.random.default_rng(3)
    (old_ref, old), (new_ref, new) = _kde(rng), _kde(rng, 30)
    for n in (2, 40):
        got = T.ce_grid_kl(old, new, LOW.tolist(), HIGH.tolist(), n, 2)
        assert got == pytest.approx(grid_kl(old_ref, new_ref, LOW, HIGH, n), rel=1e-9)


def test_monte_carlo_kl_is_the_mean_log_ratio_on_its_draws() -> None:
    rng = np.random.default_rng(4)
    (old_ref, old), (new_ref, new) = _kde(rng), _kde(rng)
    x = new.draw(500, 11)
    expected = float(np.mean(new_ref.log_density(x) - old_ref.log_density(x)))
    assert new.kl_from(old, 500, 11) == pytest.approx(expected, rel=1e-12)
    assert new.kl_from(new, 500, 11) == 0.0


def test_draws_follow_the_numpy_mixture_law() -> None:
    rng = np.random.default_rng(5)
    pts = np.array([[2.0, 1.0, 0.0], [8.0, 5.0, 0.0], [5.0, 3.0, 0.0]])
    w = np.array([0.7, 0.05, 0.25])  # uneven: a wrong component choice shows in every moment
    bw = np.array([0.3, 0.6, 0.2])
    ref, kde = CrossEntropyDensity(pts, w, bw, ()), T.Kde(pts, w, bw, [])
    n = 40000
    got, want = kde.draw(n, 123), ref.draw(rng, n)
    mean = w @ pts
    cov = (pts * w[:, None]).T @ pts - np.outer(mean, mean) + np.diag(bw**2)
    se = np.sqrt(np.diag(cov) / n)
    assert np.all(np.abs(got.mean(axis=0) - mean) < 5 * se)
    np.testing.assert_allclose(np.cov(got.T), cov, rtol=0.05, atol=5e-3)
    for d in range(3):
        assert _ks(got[:, d], want[:, d]) < _ks_critical(n, n)
    # Angles: wrapped into [-pi, pi) around a kernel at pi, as numpy wraps them.
    ref, kde = CrossEntropyDensity(pts * [1, 1, 0] + [0, 0, 3.0], w, bw + [0, 0, 0.5], (2,)), None
    kde = T.Kde(np.ascontiguousarray(ref.points), w, ref.bandwidth, [2])
    got, want = kde.draw(n, 321), ref.draw(rng, n)
    assert got[:, 2].min() >= -math.pi and got[:, 2].max() < math.pi
    assert _ks(got[:, 2], want[:, 2]) < _ks_critical(n, n)


# ---------------------------------------------------------------- the estimator
def _pair(mode: str, kl_method: str, freeze: bool, **kw: object) -> tuple[CrossEntropyEstimator, NativeCrossEntropy]:
    est = CrossEntropyEstimator(LOW, HIGH, (2,), np.random.default_rng(0), mode=mode, kl_method=kl_method,
                                freeze=freeze, **kw)
    return est, NativeCrossEntropy(est, 7)


def _assert_same_fit(est: CrossEntropyEstimator, nat: NativeCrossEntropy) -> None:
    assert nat.adaptations == est.adaptations and nat.num_goal_trajectories == est.num_goal_trajectories
    assert nat.converged == est.converged
    if est.estimate is None:
        assert not nat.core.has_estimate
        return
    points, weights, bandwidth = nat.core.estimate()
    np.testing.assert_allclose(points, est.estimate.points, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(weights, est.estimate.weights, rtol=1e-12)
    np.testing.assert_array_equal(bandwidth, est.estimate.bandwidth)
    x = np.column_stack([np.linspace(0, 10, 50), np.linspace(0, 6, 50), np.linspace(-3, 3, 50)])
    np.testing.assert_allclose(nat.density(x), est.density(x), rtol=1e-10)
    for a, b in zip(nat.history, est.history):
        assert (a.num_goal_trajectories, a.num_elite) == (b.num_goal_trajectories, b.num_elite)
        assert a.gamma == b.gamma
        assert (a.kl is None) == (b.kl is None)
        np.testing.assert_allclose(a.points, b.points, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(a.weights, b.weights, rtol=1e-12)


@pytest.mark.parametrize(
    ("mode", "kl_method", "freeze", "draws"),
    [("persistent", "monte-carlo", False, 0), ("persistent", "grid", True, 0), ("literal", "grid", True, 1),
     ("paper", "grid", True, 60), ("paper", "monte-carlo", True, 60)],
)
def test_fit_matches_numpy_in_every_mode(mode: str, kl_method: str, freeze: bool, draws: int) -> None:
    est, nat = _pair(mode, kl_method, freeze, n_v=3, rho=0.3, bandwidth=[0.5, 0.4, 0.3], kl_threshold=1e-9)
    rng = np.random.default_rng(8)
    for _ in range(40):
        q, cost = _trajectory(rng), float(rng.uniform(10.0, 30.0))
        est.add(q, cost)
        nat.add_goal_trajectory(q, cost)
        if draws:
            # Paper and literal modes re-estimate inside Sample (paper: at the first draw through the u-gate;
            # 60 draws pass it but with probability 2**-60).
            est.sample(draws)
            nat.sample_array(draws)
        _assert_same_fit(est, nat)
    assert est.adaptations >= 5
    if kl_method == "grid":
        for a, b in zip(nat.history, est.history):
            assert (a.kl is None and b.kl is None) or a.kl == pytest.approx(b.kl, rel=1e-9)


def test_kl_stop_freezes_as_numpy_does() -> None:
    # The same trajectory again and again: estimate 2 is estimate 1 with every kernel twice (KL 0 up to
    # rounding), the stop fires in both.
    est, nat = _pair("persistent", "monte-carlo", True, n_v=2)
    q = _trajectory(np.random.default_rng(9))
    for _ in range(6):
        est.add(q, 20.0)
        nat.add_goal_trajectory(q, 20.0)
    assert est.converged and nat.converged and nat.adaptations == est.adaptations == 2
    assert abs(nat.last_kl) < 1e-12 and abs(est.last_kl) < 1e-12


def _shares(nat: NativeCrossEntropy, n: int) -> float:
    return float(nat.core.sample(n)[1].mean())


def test_mode_shares_follow_algorithm_2() -> None:
    n = 4000
    rng = np.random.default_rng(10)
    # persistent: uniform until the first estimate, then a density_probability share.
    _, nat = _pair("persistent", "monte-carlo", False, n_v=2, density_probability=0.3)
    nat.add_goal_trajectory(_trajectory(rng), 20.0)
    assert _shares(nat, n) == 0.0
    nat.add_goal_trajectory(_trajectory(rng), 21.0)
    assert abs(_shares(nat, n) - 0.3) < 5 * math.sqrt(0.3 * 0.7 / n)
    # paper: density draws only while |G| mod n_v = 0 (before the stop), then u <= p.
    _, nat = _pair("paper", "grid", True, n_v=2, density_probability=0.5)
    nat.add_goal_trajectory(_trajectory(rng), 20.0)
    assert _shares(nat, n) == 0.0
    nat.add_goal_trajectory(_trajectory(rng), 21.0)
    assert abs(_shares(nat, n) - 0.5) < 5 * math.sqrt(0.25 / n) and nat.adaptations == 1
    nat.add_goal_trajectory(_trajectory(rng), 22.0)
    assert _shares(nat, n) == 0.0
    # literal: only the call that re-estimates draws the density.
    _, nat = _pair("literal", "grid", True, n_v=2)
    for c in (20.0, 21.0):
        nat.add_goal_trajectory(_trajectory(rng), c)
    flags = nat.core.sample(50)[1]
    assert flags[0] == 1.0 and flags[1:].sum() == 0.0 and nat.adaptations == 1


def test_truncated_draws_follow_the_numpy_law_and_keep_the_bounds() -> None:
    # Elite points at the box's corner: about half the kernel mass lies outside and is redrawn.
    est, nat = _pair("persistent", "monte-carlo", False, n_v=1, density_probability=1.0, bandwidth=0.5)
    q = np.array([[0.1, 0.1, 3.1], [0.2, 0.1, 3.1]])
    est.add(q, 1.0)
    nat.add_goal_trajectory(q, 1.0)
    n = 20000
    got, flags = nat.core.sample(n)
    want, _ = est.sample(n)
    assert flags.all()
    assert np.all(got >= LOW) and np.all(got <= HIGH)
    for d in range(3):
        assert _ks(got[:, d], want[:, d]) < _ks_critical(n, n)


def test_same_seed_same_draws() -> None:
    rng = np.random.default_rng(12)
    runs = []
    for _ in range(2):
        _, nat = _pair("persistent", "monte-carlo", False, n_v=2)
        r = np.random.default_rng(3)
        for _ in range(10):
            nat.add_goal_trajectory(_trajectory(r), float(r.uniform(10, 20)))
        runs.append(nat.sample_array(200))
    np.testing.assert_array_equal(runs[0], runs[1])
    del rng


# ---------------------------------------------------------------- in the planner
def _adaptive(preset: str | None, seed: int, iterations: int) -> tuple[object, object]:
    import cbf_ompl
    from cbf_ompl.ompl_edge.setups import make_geometric_setup, seed_ompl
    from cbf_ompl.planning.planner import CBFRRTstar
    from ompl import base as ob

    scene, robot = cbf_ompl.load_scene("paper"), cbf_ompl.make_robot("unicycle")
    ss = make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, adaptive=True, preset=preset)
    if preset is None:
        planner.sampler_n_v = 2  # adapt within a short test run
    ss.setPlanner(planner)
    seed_ompl(seed)
    planner.set_param("max_iterations", iterations)
    ss.solve(ob.timedPlannerTerminationCondition(120.0))
    return ss, planner


def _tree_hash(planner: object) -> str:
    import hashlib

    tree = planner._tree  # noqa: SLF001 - the grown tree, bit for bit
    return hashlib.sha256(np.ascontiguousarray(tree.states).tobytes() + np.ascontiguousarray(tree.costs).tobytes()
                          + np.ascontiguousarray(tree.parents).tobytes()).hexdigest()


@pytest.mark.parametrize("preset", [None, "paper"])
def test_adaptive_planner_samples_from_the_core_sampler(preset: str | None) -> None:
    from cbf_ompl.app.verify import verify_path

    iterations = 1500 if preset is None else 2500
    ss, planner = _adaptive(preset, 5, iterations)
    assert planner.native_loop
    vss = planner.sampler
    assert isinstance(vss, NativeCrossEntropy)
    # Every goal leaf reached the core's G once (the core added it, the shell did not add it again).
    assert vss.num_goal_trajectories == planner.num_goal_trajectories > 0
    assert vss.adaptations > 0 and vss.density_draws > 0
    if preset == "paper":
        # No goal bias: every sample of every iteration came from the sampler.
        assert vss.density_draws + vss.core.uniform_draws == planner.iterations
        assert planner.sampler_mode == "paper" and vss.core.options.mode == _core.CrossEntropyMode.paper
    stats = planner.statistics()
    assert stats["sampler_adaptations"] == vss.adaptations
    assert len(stats["sampler_kl_history"]) == vss.adaptations
    assert ss.haveExactSolutionPath()
    path = ss.getSolutionPath()
    states = np.array([planner.robot.state_from_ompl(path.getState(i)) for i in range(path.getStateCount())])
    report = verify_path(states, planner.scene, planner.robot)
    assert report.unsafe_states == 0 and report.unsafe_segments == 0


def test_adaptive_planner_same_seed_same_tree() -> None:
    hashes = [_tree_hash(_adaptive(None, 9, 800)[1]) for _ in range(2)]
    assert hashes[0] == hashes[1]
    assert _tree_hash(_adaptive(None, 10, 800)[1]) != hashes[0]


def test_installed_sampler_stays_on_the_numpy_path() -> None:
    import cbf_ompl
    from cbf_ompl.ompl_edge.setups import make_geometric_setup
    from cbf_ompl.planning import cross_entropy
    from cbf_ompl.planning.planner import CBFRRTstar
    from ompl import base as ob

    scene, robot = cbf_ompl.load_scene("empty"), cbf_ompl.make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    si = ss.getSpaceInformation()
    cross_entropy.install(si, robot)
    planner = CBFRRTstar(si, scene, robot, adaptive=True)
    ss.setPlanner(planner)
    planner.set_param("max_iterations", 60)
    ss.solve(ob.timedPlannerTerminationCondition(30.0))
    assert isinstance(planner.sampler, cross_entropy.CrossEntropySampler)
    assert planner.sampler.num_goal_trajectories == planner.num_goal_trajectories > 0
