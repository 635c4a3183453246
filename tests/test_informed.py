"""Informed sampling (``plan/informed.hpp``, ``planning/informed.py``) and the cut goal edge (issue 24, items 1 and 4).

The draw must lie in the hyperspheroid and the box, be uniform on their
intersection (a chi-square check that a biased draw fails), and the planner
must use it only once a solution exists; ``preset="paper"`` keeps it off.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ompl import util as ou

from cbf_ompl import load_scene, make_robot, verify_path
from cbf_ompl.native import _core
from cbf_ompl.ompl_edge.setups import make_geometric_setup
from cbf_ompl.planning.informed import informed_point, informed_transverse, prolate_contains
from cbf_ompl.planning.planner import CBFRRTstar

ou.setLogLevel(ou.LOG_WARN)

points = _core._testing.informed_points  # noqa: SLF001 - the core's test hook


def _inside(x: np.ndarray, a: Any, b: Any, c: float) -> np.ndarray:
    da = np.linalg.norm(x - np.asarray(a), axis=1)
    db = np.linalg.norm(x - np.asarray(b), axis=1)
    return da + db <= c * (1.0 + 1e-12) + 1e-12


coord = st.floats(-10.0, 10.0)


@settings(max_examples=60, deadline=None)
@given(
    dim=st.sampled_from([2, 3]),
    data=st.data(),
    extra=st.floats(0.0, 8.0),
    seed=st.integers(0, 2**32),
)
def test_informed_points_lie_in_the_hyperspheroid_and_the_box(dim: int, data: Any, extra: float, seed: int) -> None:
    a = [data.draw(coord) for _ in range(dim)]
    b = [data.draw(coord) for _ in range(dim)]
    lo = [data.draw(st.floats(-12.0, 0.0)) for _ in range(dim)]
    hi = [lo[i] + data.draw(st.floats(0.5, 20.0)) for i in range(dim)]
    c = math.dist(a, b) + extra
    x = np.asarray(points(a, b, c, lo, hi, 200, seed))
    ok = np.all(np.isfinite(x), axis=1)
    x = x[ok]
    assert np.all(_inside(x, a, b, c))
    assert np.all((x >= np.asarray(lo)) & (x < np.asarray(hi)))
    # The Python reference's draw obeys the same.
    rng = np.random.default_rng(seed)
    for _ in range(20):
        y = informed_point(rng, a, b, c, lo, hi)
        if y is not None:
            assert _inside(y[None, :], a, b, c)[0]
            assert np.all((y >= np.asarray(lo)) & (y < np.asarray(hi)))


def _chi2_cells(x: np.ndarray, a: Any, b: Any, c: float, lo: Any, hi: Any, bins: int = 6) -> float:
    """Chi-square of the draws' cell counts against the cells' share of the intersection's area.

    The shares come from a fine grid over the box (the exact law of a uniform
    draw on the intersection), cells of a ``bins x bins`` grid over the box.
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    g = 600
    gx, gy = np.meshgrid(
        lo[0] + (np.arange(g) + 0.5) * (hi[0] - lo[0]) / g, lo[1] + (np.arange(g) + 0.5) * (hi[1] - lo[1]) / g
    )
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    keep = prolate_contains(grid, a, b, c)

    def cells(p: np.ndarray) -> np.ndarray:
        idx = np.clip(((p - lo) / (hi - lo) * bins).astype(int), 0, bins - 1)
        return np.bincount(idx[:, 0] * bins + idx[:, 1], minlength=bins * bins)

    share = cells(grid[keep]) / keep.sum()
    observed = cells(x)
    expected = share * len(x)
    used = expected > 5.0
    assert used.sum() >= 8
    return float((((observed - expected) ** 2)[used] / expected[used]).sum()), int(used.sum())


# 99.9% quantiles of chi-square with k - 1 degrees of freedom, k <= 36.
def _chi2_limit(k: int) -> float:
    dof = k - 1
    # Wilson-Hilferty with z = 3.09 (p = 0.999).
    return dof * (1.0 - 2.0 / (9.0 * dof) + 3.09 * math.sqrt(2.0 / (9.0 * dof))) ** 3


CASES = [
    # Hyperspheroid well inside the box (drawn from the set, no rejection).
    ((2.0, 2.0), (8.0, 5.0), 8.0, (-5.0, -5.0), (15.0, 15.0)),
    # The box cuts the set (drawn from the set, rejected by the box).
    ((1.0, 1.0), (9.0, 8.0), 12.0, (0.0, 0.0), (10.0, 10.0)),
    # The set is larger than the box (drawn from the box, rejected by the set).
    ((1.0, 1.0), (9.0, 9.0), 13.0, (0.0, 0.0), (10.0, 10.0)),
]


@pytest.mark.parametrize("a, b, c, lo, hi", CASES)
def test_core_draw_is_uniform_on_the_intersection(a: Any, b: Any, c: float, lo: Any, hi: Any) -> None:
    x = np.asarray(points(list(a), list(b), c, list(lo), list(hi), 20000, 12345))
    assert np.all(np.isfinite(x))
    chi2, k = _chi2_cells(x, a, b, c, lo, hi)
    assert chi2 < _chi2_limit(k), (chi2, k)


@pytest.mark.parametrize("a, b, c, lo, hi", CASES[:2])
def test_reference_draw_is_uniform_on_the_intersection(a: Any, b: Any, c: float, lo: Any, hi: Any) -> None:
    rng = np.random.default_rng(54321)
    x = np.array([informed_point(rng, a, b, c, lo, hi) for _ in range(6000)])
    chi2, k = _chi2_cells(x, a, b, c, lo, hi)
    assert chi2 < _chi2_limit(k), (chi2, k)


def test_the_check_fails_for_a_biased_draw() -> None:
    """The uniformity check has power: a draw with the radius uniform (not by its square root) fails it."""
    a, b, c, lo, hi = CASES[0]
    rng = np.random.default_rng(1)
    n = 20000
    rad, ang = rng.random(n), rng.uniform(-math.pi, math.pi, n)
    d = math.dist(a, b)
    u = (np.asarray(b) - np.asarray(a)) / d
    v = np.array([-u[1], u[0]])
    centre = 0.5 * (np.asarray(a) + np.asarray(b))
    x = centre + np.outer(0.5 * c * rad * np.cos(ang), u) + np.outer(0.5 * math.sqrt(c * c - d * d) * rad * np.sin(ang), v)
    chi2, k = _chi2_cells(x, a, b, c, lo, hi)
    assert chi2 > _chi2_limit(k)


def test_3d_draw_is_uniform_in_the_unit_ball_image() -> None:
    """In 3-D, mapped back to the unit ball the radius cubed is uniform (decile counts)."""
    a, b, c = [1.0, 2.0, 0.5], [6.0, -1.0, 3.0], 9.0
    x = np.asarray(points(a, b, c, [-20.0] * 3, [20.0] * 3, 20000, 7))
    fa, fb = np.asarray(a), np.asarray(b)
    d = float(np.linalg.norm(fb - fa))
    u = (fb - fa) / d
    rel = x - 0.5 * (fa + fb)
    along = rel @ u
    perp = np.linalg.norm(rel - np.outer(along, u), axis=1)
    r2 = (along / (0.5 * c)) ** 2 + (perp / (0.5 * math.sqrt(c * c - d * d))) ** 2
    counts = np.bincount(np.minimum((r2**1.5 * 10).astype(int), 9), minlength=10)
    expected = len(x) / 10
    assert float(((counts - expected) ** 2 / expected).sum()) < _chi2_limit(10)


def test_admissible_diameter_adds_the_goal_radius() -> None:
    """c + r: a path ending on the near side of the goal ball still lies in the set (c - r would cut it off)."""
    a, g, r = np.array([0.0, 0.0]), np.array([10.0, 0.0]), 1.0
    # The straight path to the goal ball's nearest point costs 9 and passes (4.5, 0) ... and (9, 0).
    c = 9.0
    end = np.array([9.0, 0.0])
    t = informed_transverse(c, r)
    assert prolate_contains(end, a, g, t)[0]
    assert not prolate_contains(end, a, g, c - r)[0]


# ---------------------------------------------------------------- in the planner


def _plan(robot_name: str = "single-integrator", iterations: int = 1500, **params: Any) -> CBFRRTstar:
    scene = load_scene("paper")
    robot = make_robot(robot_name)
    ss = make_geometric_setup(scene, robot)
    p = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=iterations, **params)
    ss.setPlanner(p)
    ss.setup()
    ou.RNG.setSeed(4)
    ss.solve(120.0)
    return p


@pytest.mark.parametrize("native", [True, False])
def test_informed_samples_follow_the_fraction_after_the_first_solution(native: bool) -> None:
    scene = load_scene("paper")
    robot = make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    p = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=400 if native else 150,
                   informed_fraction=1.0, goal_bias=0.0)
    p.use_native_loop = native
    ss.setPlanner(p)
    ss.setup()
    ss.solve(120.0)
    assert p.native_loop is native
    first = p.first_solution_iteration
    assert first is not None
    after = p.iterations - first - 1
    stats = p.statistics()
    # Every sample after the solution's iteration is informed (fallbacks are ~1e-13 likely here).
    assert stats["informed_samples"] == after > 0


def test_paper_preset_draws_no_informed_sample_and_keeps_whole_goal_edges() -> None:
    """preset="paper": no informed draw, and goal edges drive on into the goal as before (core_tree_hash: same trees)."""
    p = _plan(iterations=600, preset="paper", adaptive=True)
    assert p.statistics()["informed_samples"] == 0
    assert p.get_param("informed_fraction") == 0.0 and p.get_param("goal_edge_cut") is False
    edges = _goal_leaf_edges(p)
    assert edges
    assert any(p.goal.contains(p.robot.position(states))[1:-1].any() for states, _, _ in edges)


def _goal_leaf_edges(p: CBFRRTstar) -> list[np.ndarray]:
    tree = p._tree  # noqa: SLF001
    out = []
    for g in tree.goal_indices():
        g = int(g)
        if g == 0:
            continue
        edge = tree.edge(g)
        assert edge is not None
        out.append(edge)
    return out


@pytest.mark.parametrize("robot_name", ["single-integrator", "unicycle", "double-integrator"])
def test_goal_edges_end_at_their_first_state_in_the_goal(robot_name: str) -> None:
    # Shortcutting off: a shortcut reparents a goal leaf with an exact edge that
    # ends at the leaf's state and may cross the goal before it (still safe, but
    # not a goal extension's edge, which is what this test is about).
    # 250 iterations: 15-30 goal leaves (first solution near iteration 60-80); each costs a verifier call.
    p = _plan(robot_name, iterations=250, goal_edge_cut=True, path_shortcut=False)
    goal = p.goal
    edges = _goal_leaf_edges(p)
    assert edges
    for states, inputs, _ in edges:
        inside = goal.contains(p.robot.position(states))
        assert inside[-1]
        # No state before the last (the start excepted) is in the goal.
        assert not inside[1:-1].any()
        # Every cut edge passes the independent verifier, states, segments and inputs.
        assert verify_path(states, p.scene, p.robot, controls=inputs).safe
    best = p._tree.best_goal()  # noqa: SLF001
    states, inputs, _ = p._tree.dense_trajectory(best)  # noqa: SLF001
    assert verify_path(states, p.scene, p.robot, controls=inputs).safe


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32), n=st.integers(2, 40))
def test_cut_at_goal_keeps_the_prefix_to_the_first_state_in_the_goal(seed: int, n: int) -> None:
    """The reference's cut on random walks: a prefix, ending at the first in-goal state after the start."""
    from cbf_ompl.planning.goal_disc import GoalDisc
    from cbf_ompl.planning.growth import cut_at_goal

    robot = make_robot("single-integrator")
    rng = np.random.default_rng(seed)
    states = np.cumsum(rng.normal(0.0, 0.3, size=(n, 2)), axis=0)
    inputs, durations = rng.normal(size=(n - 1, 2)), np.full(n - 1, 0.05)
    goal = GoalDisc((float(states[-1, 0]), float(states[-1, 1])), 0.4)
    arc = float(np.linalg.norm(np.diff(states, axis=0), axis=1).sum())
    (s, u, d), a = cut_at_goal(robot, goal, (states, inputs, durations), arc)
    k = len(s) - 1
    assert k >= 1 and len(u) == k and len(d) == k
    np.testing.assert_array_equal(s, states[: k + 1])
    inside = goal.contains(states)
    assert inside[k] and not inside[1:k].any()
    assert a == pytest.approx(float(np.linalg.norm(np.diff(s, axis=0), axis=1).sum()), rel=1e-12, abs=1e-12)
