"""Issue 24 target 3: the unicycle's exact rows, the bound they are pruned with, and the row counters.

The core prunes an exact row once its arc plus a lower bound on the arc left
reaches the row's cost bound (``steer/steering.hpp``, ``run_exact``). For the
unicycle that lower bound is the straight distance of the reference point
to the target's: the row's cost is the arc of the reference point (the sum
of the chords between its recorded positions, the terminal connection's
included), and the terminal connection turns on the spot (``v_min <= 0``
is required), which costs no arc. So no bound that counts the turn the
heading needs is admissible: a row that starts facing away from a target
behind it reaches at exactly the straight distance (tested below), and the
CBF rows of the unicycle never constrain its turn rate (``cbf_row``: in 2-D
the row is ``-(g.e) v <= alpha h``), so obstacles can hold ``v`` at 0 while
it turns.

Checked here: the straight-line bound holds from every recorded state of
every reached edge (2-D and 3-D); a row pruned with a limit just above its
own arc would not have been (pruning drops only rows that cannot beat their
limit, so the tree is the one the unpruned rows grow); a turn-counting bound
(the minimum turning radius ``v_max / omega_max`` times the heading error)
is exceeded by a reached edge; and the planner's row counters
(``row_stats``) add up.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from cbf_ompl.geometry.scene import Scene
from cbf_ompl.native import _core
from cbf_ompl.robots import make_robot
from cbf_ompl.steering import ExactSteering, SteerStatus
from budgets import examples
from planner_helpers import ROOM2D, ROOM3D_NO_ELLIPSOID, arc_left

# planner_helpers' 2-D room and a circle.
_ROOM2D = {**ROOM2D, "obstacles": [*ROOM2D["obstacles"], {"kind": "circle", "center": [5.5, 1.5], "radius": 0.5}]}
_FREE = {"name": "free", "bounds": [[-10.0, 10.0], [-10.0, 10.0]], "start": [0.0, 0.0], "goal": [5.0, 5.0],
         "goal_radius": 0.5, "robot_radius": 0.1, "obstacles": []}


def straight_bound(q: np.ndarray, target: np.ndarray, dim: int) -> float:
    """The lower bound the core prunes unicycle rows with: the reference point's straight distance."""
    return float(np.linalg.norm(np.asarray(target[:dim]) - np.asarray(q[:dim])))


def turn_bound(q: np.ndarray, target: np.ndarray, dim: int) -> float:
    """A turn-counting candidate, NOT admissible: the minimum turning radius times the heading error."""
    robot = make_robot("unicycle")
    d = np.asarray(target[:2]) - np.asarray(q[:2])
    err = abs(math.remainder(math.atan2(d[1], d[0]) - float(q[dim]), 2.0 * math.pi))
    return max(straight_bound(q, target, dim), robot.v_max / robot.omega_max * err)


#: The bound the property test checks; swapping in ``turn_bound`` makes it fail (seen).
ROW_BOUND: Callable[[np.ndarray, np.ndarray, int], float] = straight_bound


def _pair(draw: st.DrawFn, dim: int, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """A start and a target up to 1.5 m apart inside the bounds, any headings, both safe."""
    bounds = np.asarray(scene.bounds, dtype=float)
    fl = st.floats(0.0, 1.0, allow_nan=False)
    yaw = st.floats(-math.pi, math.pi, allow_nan=False)
    p0 = np.array([lo + 0.2 + draw(fl) * (hi - lo - 0.4) for lo, hi in bounds])
    step = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(dim)])
    p1 = np.clip(p0 + 1.5 * step / max(1.0, float(np.linalg.norm(step))), bounds[:, 0] + 0.2, bounds[:, 1] - 0.2)
    assume(bool(np.all(scene.barriers().is_safe(np.stack([p0, p1])))))
    return np.concatenate([p0, [draw(yaw)]]), np.concatenate([p1, [draw(yaw)]])


def _steering(dim: int, scene: Scene) -> ExactSteering:
    ex = ExactSteering(make_robot("unicycle", dim=dim), scene.barriers(), max_steps=300)
    assert isinstance(ex.core, _core.Unicycle3DSteering if dim == 3 else _core.UnicycleSteering)
    return ex


@settings(max_examples=examples(ci=60, dev=300), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dim=st.sampled_from([2, 3]), data=st.data())
def test_the_row_bound_holds_from_every_state_of_a_reached_edge(dim: int, data: st.DataObject) -> None:
    """The arc an exact edge still adds from each recorded state is at least ROW_BOUND there."""
    scene = Scene.from_dict(ROOM3D_NO_ELLIPSOID if dim == 3 else _ROOM2D)
    q0, q1 = _pair(data.draw, dim, scene)
    res = _steering(dim, scene).steer(q0[None], q1[None])
    if res.status[0] != SteerStatus.REACHED:
        return
    n = int(res.num_states[0])
    states = res.states[0, :n]
    left = arc_left(states, dim)
    assert left[0] == pytest.approx(res.arc_length[0], rel=1e-9, abs=1e-12)
    for k in range(n):
        assert left[k] >= ROW_BOUND(states[k], q1, dim) - 1e-9, k


@settings(max_examples=examples(ci=40, dev=200), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dim=st.sampled_from([2, 3]), data=st.data())
def test_pruning_keeps_every_row_that_beats_its_limit(dim: int, data: st.DataObject) -> None:
    """A limit just above a reached row's own arc leaves it reached, bit for bit; one below the straight distance prunes at once."""
    scene = Scene.from_dict(ROOM3D_NO_ELLIPSOID if dim == 3 else _ROOM2D)
    q0, q1 = _pair(data.draw, dim, scene)
    ex = _steering(dim, scene)
    free = ex.steer(q0[None], q1[None])
    zero = np.zeros(1)
    if free.status[0] == SteerStatus.REACHED:
        arc = float(free.arc_length[0])
        kept = ex.steer(q0[None], q1[None], cost_offsets=zero, cost_bounds=np.array([arc + 1e-9]))
        assert kept.status[0] == SteerStatus.REACHED
        n = int(free.num_states[0])
        assert int(kept.num_states[0]) == n
        assert np.array_equal(kept.states[0, :n], free.states[0, :n])
    straight = straight_bound(q0, q1, dim)
    assume(straight > 0.1)
    cut = ex.steer(q0[None], q1[None], cost_offsets=zero, cost_bounds=np.array([0.99 * straight]))
    assert cut.status[0] in (SteerStatus.PRUNED, SteerStatus.REACHED)
    if cut.status[0] == SteerStatus.PRUNED:
        assert int(cut.num_states[0]) == 1
    else:  # the start is already within the tolerance of the target (no step): not prunable
        assert int(free.status[0]) == SteerStatus.REACHED


def test_a_turn_counting_bound_is_exceeded_by_a_reached_edge() -> None:
    """Facing away from a target 0.3 m behind: reached at exactly the straight distance, the turn is free."""
    ex = _steering(2, Scene.from_dict(_FREE))
    q0, q1 = np.array([0.0, 0.0, math.pi]), np.array([0.3, 0.0, math.pi])
    res = ex.steer(q0[None], q1[None])
    assert res.status[0] == SteerStatus.REACHED
    assert float(res.arc_length[0]) == pytest.approx(0.3, abs=1e-12)
    assert turn_bound(q0, q1, 2) == pytest.approx(math.pi / 3.0)
    assert turn_bound(q0, q1, 2) > float(res.arc_length[0]) + 0.5


def _core_planner(iterations: int) -> tuple[object, object]:
    """The unicycle's core planner on _ROOM2D, straight through the bindings."""
    scene = Scene.from_dict(_ROOM2D)
    ex = _steering(2, scene)
    tree = _core.Tree(3, 2, 2)
    tree.add_root(np.array([1.0, 1.0, 0.0]))
    cfg = _core.PlannerConfig()
    cfg.sample_low, cfg.sample_high = [0.0, 0.0, -math.pi], [8.0, 6.0, math.pi]
    cfg.goal, cfg.goal_radius = [7.0, 5.0], 0.5
    cfg.exact.max_steps = 300
    pl = _core.UnicyclePlanner(tree, ex.core, ex.core, cfg, 5)
    while pl.iterations < iterations:
        pl.run(iterations - pl.iterations, 1e9)
    return pl, tree


def test_row_counters_add_up() -> None:
    pl, _ = _core_planner(300)
    st_ = np.asarray(pl.row_stats)
    assert st_.shape == (2, 10, 5)
    assert st_[:, :, 0].sum() > 0
    pruned = int(SteerStatus.PRUNED)
    reached = int(SteerStatus.REACHED)
    # Rows pruned before a step are among the pruned rows; only the PRUNED entry counts them.
    assert np.all(st_[:, pruned, 4] <= st_[:, pruned, 0])
    assert st_[:, [s for s in range(10) if s != pruned], 4].sum() == 0
    # Every reparenting is a reached rewire row; the rows' QP solves are part of the planner's.
    assert st_[1, reached, 0] >= pl.rewires
    assert 0 < st_[:, :, 3].sum() <= pl.qp_solves
    # Only reached rows have a terminal connection.
    assert st_[:, [s for s in range(10) if s != reached], 2].sum() == 0
