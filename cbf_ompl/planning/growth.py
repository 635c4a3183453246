r"""The steps of one CBF-RRT* iteration on a :class:`~cbf_ompl.planning.tree.SearchTree`.

Algorithm 1 of the paper, one function per step, each working on the tree,
the steering objects and plain numbers (no OMPL objects), so that
:class:`~cbf_ompl.planning.planner.CBFRRTstar` only sequences them and a native
planner loop can replace them one by one:

1. **Sample** (:func:`sample_state`): with probability ``goal_bias`` a point
   of the goal ball (the problem definition's goal as a
   :class:`~cbf_ompl.planning.goal_disc.GoalDisc`, a disc in 2-D, a ball in
   3-D), otherwise the adaptive sampler's draw when it has one,
   otherwise uniform in the bounds (yaw in :math:`[-\pi, \pi)`, velocity in
   the speed box). Once a solution exists, with probability
   ``informed_fraction`` a non-goal sample is informed instead (its reference
   point uniform on the admissible hyperspheroid of
   :mod:`~cbf_ompl.planning.informed`).
2. **Nearest** vertex by the reference point's Euclidean distance, and
3. **Comp_uOL**: the target is the sample pulled to within ``range``
   (:math:`\eta`) of the nearest vertex in position; other components come
   from the sample. Then
4. **ExpLPlanning** (exploratory CBF-QP steering) gives a safe trajectory
   whose end is the new state; it is kept unless it made no step
   (:func:`extend`).
5. **Near** set within :math:`r = \min(\lambda(\log|V|/|V|)^{1/(d+1)}, \eta)`
   and
6. **choose parent** among the near vertices with one batched call of the
   exact CLF-CBF-QP steering (``ExtLPlanning``) to the new state
   (:func:`choose_parent`).
7. **Rewire** every near vertex that the new vertex reaches more cheaply
   (one batched exact-steering call), propagating the cost change to the
   descendants (:func:`rewire`). Exact steering ends *exactly* at the target
   state, so a rewired vertex keeps its state and its children's edges stay
   attached.
8. **extToGoal** (:func:`extend_to_goal`): exploratory steering from the new
   vertex to the goal; a trajectory that ends in the goal disc becomes a goal
   leaf (recorded in :math:`\mathcal{G}` by the planner). With
   ``goal_any_vertex`` (:func:`mark_if_in_goal`) an ordinary vertex whose
   position lies in the goal disc is a solution too (it stays extendable).

The edge cost is the arc length of the reference point. Every tree state and
every straight segment between consecutive integration states is safe by
construction of the steering (no collision checking).

Both exact-steering steps prune by the straight-line lower bound
:math:`c(v) + \|p_v - p_{new}\|` before steering: an edge is never shorter
than the straight line, so a pruned row could not have won.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import ParameterError
from ..robots import Robot
from ..geometry.scene import Scene
from ..native import _core
from ..steering import ExactSteering, ExploratorySteering, SteeringResult
from .adaptive_sampling import ArraySampler
from .goal_disc import GoalDisc
from .informed import informed_point, informed_transverse
from .reference_point import heading_to, position_of, sample_ball, with_position
from .state_io import PlannerStateIO
from .tree import Edge, SearchTree, near_radius

__all__ = [
    "COST_EPS",
    "Extension",
    "GrowthConfig",
    "ReferenceLoop",
    "Slice",
    "choose_parent",
    "cut_at_goal",
    "extend",
    "extend_to_goal",
    "mark_if_in_goal",
    "result_edge",
    "rewire",
    "sample_box",
    "sample_state",
    "uniform_state",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Stop = Callable[[], bool] | None

#: Costs closer than this are treated as equal, so that rounding in the arc
#: lengths never triggers a rewire that does not really improve anything.
#: The core's value (``plan/planner.hpp``): both loops compare alike.
COST_EPS: float = _core.COST_EPS


@dataclass
class Extension:
    """A new state reached from the tree, before it is inserted.

    Attributes
    ----------
    state
        The new state :math:`q_{new}`.
    parent, cost, arc, edge
        Its parent, cost-to-come, edge arc length and edge (from the
        exploratory steering, or the cheaper exact one of choose-parent).
    near, near_d2
        The near set (ascending ids) and its squared reference-point
        distances to :math:`q_{new}`; empty without rewiring.
    qp_solves
        QP solves of the choose-parent steering.
    """

    state: FloatArray
    parent: int
    cost: float
    arc: float
    edge: Edge
    near: IntArray
    near_d2: FloatArray
    qp_solves: int


def result_edge(res: SteeringResult, i: int) -> Edge:
    """Row ``i`` of a steering result as an edge (views; the tree copies them)."""
    n = int(res.num_states[i])
    return res.states[i, :n], res.inputs[i, : n - 1], res.durations[i, : n - 1]


def sample_box(robot: Robot, scene: Scene, velocity_fraction: float = 1.0) -> tuple[FloatArray, FloatArray]:
    """The box uniform samples are drawn from: ``(low, high)``, one entry per state component.

    Position (the leading ``scene.dim`` components, see
    :mod:`~cbf_ompl.planning.reference_point`) in the scene bounds, every
    other component in the robot's
    :meth:`~cbf_ompl.robots.Robot.internal_state_bounds` (angles in
    :math:`[-\\pi, \\pi)`, the double integrator's velocities in
    :math:`[-f v_{max}, f v_{max}]` with ``f = velocity_fraction``, the
    planner's ``velocity_sample_fraction``).

    Raises
    ------
    ParameterError
        On field ``"internal_state_bounds"`` when the robot's bounds do not
        have one finite ``low <= high`` pair per component after the position.
    """
    n = robot.state_dim
    low, high = np.empty(n), np.empty(n)
    bounds = np.asarray(scene.bounds, dtype=float).reshape(-1, 2)
    dim = len(bounds)
    low[:dim], high[:dim] = bounds[:, 0], bounds[:, 1]
    lo, hi = (np.asarray(b, dtype=float).reshape(-1) for b in robot.internal_state_bounds(velocity_fraction))
    if lo.shape != (n - dim,) or hi.shape != (n - dim,) or not (np.all(np.isfinite(lo)) and np.all(lo <= hi)):
        raise ParameterError(
            "internal_state_bounds", f"{lo.tolist()}, {hi.tolist()}",
            f"{type(robot).__name__} must give {n - dim} finite low <= high pairs (state components {dim}..{n - 1})",
        )
    low[dim:], high[dim:] = lo, hi
    return low, high


def uniform_state(rng: np.random.Generator, robot: Robot, scene: Scene, velocity_fraction: float = 1.0) -> FloatArray:
    """A state uniform in :func:`sample_box`."""
    low, high = sample_box(robot, scene, velocity_fraction)
    return np.array([rng.uniform(lo, hi) for lo, hi in zip(low, high)])


def sample_state(
    rng: np.random.Generator,
    robot: Robot,
    scene: Scene,
    goal: GoalDisc,
    goal_bias: float,
    adaptive_sampler: Any,
    si: Any,
    velocity_fraction: float = 1.0,
    *,
    informed_fraction: float = 0.0,
    best_cost: float = math.inf,
    root: FloatArray | None = None,
) -> tuple[FloatArray, bool]:
    """Step 1: the goal ball with probability ``goal_bias``, else the adaptive sampler (if any), else uniform.

    Returns the sample and whether it is an informed one.

    ``adaptive_sampler`` is an ``ob.ValidStateSampler`` with
    ``add_goal_trajectory`` (drawn through its numpy ``sample_array`` when it
    has one) or None; ``si`` allocates the OMPL state otherwise.

    With a solution (``best_cost`` finite) and ``informed_fraction`` > 0, a
    non-goal sample is informed with that probability: its reference point
    uniform on the hyperspheroid of :mod:`~cbf_ompl.planning.informed` (foci
    ``root``'s reference point and the goal centre, transverse diameter
    ``best_cost`` plus the goal radius) within the sample box, its other
    components uniform; the sampler's draw otherwise. The same mixture rule
    as the core's ``Planner::sample`` (``plan/planner.hpp``).
    """
    if rng.random() < goal_bias:
        q = uniform_state(rng, robot, scene, velocity_fraction)
        return with_position(robot, q, sample_ball(rng, goal.center, goal.inner_radius)), False
    if informed_fraction > 0.0 and math.isfinite(best_cost) and rng.random() < informed_fraction:
        q = uniform_state(rng, robot, scene, velocity_fraction)
        low, high = sample_box(robot, scene, velocity_fraction)
        dim = len(goal.center)
        x = informed_point(
            rng, root, goal.center, informed_transverse(best_cost, goal.inner_radius), low[:dim], high[:dim]
        )
        # The box rejected every draw: the uniform state stands.
        return (q, False) if x is None else (with_position(robot, q, x), True)
    vss = adaptive_sampler
    if vss is not None:
        n = robot.state_dim
        if isinstance(vss, ArraySampler):
            # numpy fast path: no OMPL state in the inner loop.
            q = np.asarray(vss.sample_array(1), dtype=float).reshape(-1)
        else:
            st = si.allocState()
            q = PlannerStateIO(si, robot).read(st) if vss.sample(st) else np.full(n, np.nan)
        if q.shape == (n,) and np.all(np.isfinite(q)):
            return q, False
    return uniform_state(rng, robot, scene, velocity_fraction), False


def extend(
    tree: SearchTree, explore: ExploratorySteering, robot: Robot, q_s: FloatArray, eta: float, stop: Stop,
    min_extension: float = 0.0,
) -> tuple[Extension | None, int]:
    """Steps 2-4: nearest vertex, target within :math:`\\eta`, exploratory steering.

    Returns the extension (None when the steering made no step, or moved the
    reference point less than ``min_extension`` and less than half the way
    to its target: a steering held at a wall, native/src/plan/stall.hpp) and
    the QP solves it took.
    """
    p_s = position_of(robot, q_s)
    i_near, d2 = tree.nearest(p_s)
    q_near = tree.state(i_near)
    dist = math.sqrt(d2)
    target = q_s.copy()
    if dist > 0.0:
        p_near = position_of(robot, q_near)
        with_position(robot, target, p_near + (min(eta, dist) / dist) * (p_s - p_near))
    res = explore.steer(q_near[None, :], target[None, :], stop)
    qp = int(res.qp_solves.sum())
    if res.num_states[0] <= 1:
        return None, qp
    p_from = position_of(robot, q_near)
    moved, aim = position_of(robot, res.end_states[0]) - p_from, position_of(robot, target) - p_from
    # Held (plan/stall.hpp): short, and short of half the way it was sent.
    moved2 = float(moved @ moved)
    if min_extension > 0.0 and moved2 < min_extension * min_extension and 4.0 * moved2 < float(aim @ aim):
        return None, qp
    arc = float(res.arc_length[0])
    ext = Extension(
        state=res.end_states[0].copy(),
        parent=i_near,
        cost=tree.cost(i_near) + arc,
        arc=arc,
        edge=result_edge(res, 0),
        near=np.empty(0, dtype=np.int64),
        near_d2=np.empty(0),
        qp_solves=0,
    )
    return ext, qp


def choose_parent(
    tree: SearchTree,
    exact: ExactSteering,
    robot: Robot,
    ext: Extension,
    rewire_factor: float,
    eta: float,
    stop: Stop,
) -> None:
    """Steps 5-6: fill ``ext.near`` and move ``ext`` to the cheapest near parent that exact steering reaches."""
    n = len(tree)
    q_new = ext.state
    r = near_radius(n, q_new.shape[0], rewire_factor, eta)
    near, dn = tree.near(position_of(robot, q_new), r)
    ext.near, ext.near_d2 = near, dn
    costs = tree.costs
    lower = costs[near] + np.sqrt(dn)
    keep = (lower < ext.cost - COST_EPS) & (near != ext.parent)
    # Most promising first: with a shared bound each reached row tightens
    # the bound the later rows are pruned against.
    order = np.argsort(lower[keep], kind="stable")
    rows = near[keep][order]
    if not len(rows):
        return
    ex = exact.steer(
        tree.states[rows],
        np.repeat(q_new[None, :], len(rows), axis=0),
        stop,
        cost_offsets=costs[rows],
        cost_bounds=np.full(len(rows), ext.cost - COST_EPS),
        shared_bound=True,
    )
    ext.qp_solves += int(ex.qp_solves.sum())
    # A row that reaches with no step (the near vertex *is* q_new) has no edge to insert.
    cand = np.where(ex.reached & (ex.num_states >= 2), costs[rows] + ex.arc_length, np.inf)
    k = int(np.argmin(cand))
    if cand[k] < ext.cost - COST_EPS:
        ext.parent, ext.cost, ext.arc = int(rows[k]), float(cand[k]), float(ex.arc_length[k])
        ext.edge = result_edge(ex, k)


def rewire(tree: SearchTree, exact: ExactSteering, i_new: int, ext: Extension, stop: Stop) -> tuple[int, int]:
    """Step 7: reparent near vertices that ``i_new`` reaches more cheaply; returns (rewires, QP solves)."""
    near = ext.near
    cost_new = ext.cost
    costs = tree.costs  # taken after i_new was added: live through the reparenting below
    dist_new = np.sqrt(ext.near_d2)
    # Same lower bound as in choose_parent: only vertices that could get cheaper.
    others = near[(near != ext.parent) & (cost_new + dist_new < costs[near] - COST_EPS)]
    if not len(others):
        return 0, 0
    q_new = tree.state(i_new)
    ex = exact.steer(
        np.repeat(q_new[None, :], len(others), axis=0),
        tree.states[others],
        stop,
        cost_offsets=np.full(len(others), cost_new),
        cost_bounds=costs[others] - COST_EPS,
    )
    count = 0
    # A near vertex with q_new's very state is reached with no step: there is
    # no edge to give it (the tree refuses one of a single state), so it keeps its parent.
    for k in np.flatnonzero(ex.reached & (ex.num_states >= 2)):
        j = int(others[k])
        c = cost_new + float(ex.arc_length[k])
        if c < costs[j] - COST_EPS:
            tree.reparent(j, i_new, c, result_edge(ex, int(k)), float(ex.arc_length[k]))
            count += 1
    return count, int(ex.qp_solves.sum())


def extend_to_goal(
    tree: SearchTree,
    explore: ExploratorySteering,
    robot: Robot,
    goal: GoalDisc,
    i_new: int,
    reach: float,
    stop: Stop,
    cut: bool = False,
) -> tuple[int, int]:
    """Step 8: exploratory steering from ``i_new`` to the goal centre; returns (goal leaf or -1, QP solves).

    Only vertices within ``reach`` (``goal_extension_range``) of the goal
    centre try; the target heading is along the straight line to the goal.
    With ``cut`` (``goal_edge_cut``) the leaf is the first state after the
    start inside the goal (:func:`cut_at_goal`). The target stays the
    centre, not the disc's nearest point: a boundary target is reached only
    to the steering's tolerance (the end may stay outside), while the line
    to the centre crosses the boundary at the nearest point.
    """
    q = tree.state(i_new)
    centre = np.asarray(goal.center, dtype=float)
    p = position_of(robot, q)
    if float(np.linalg.norm(centre - p)) > reach:
        return -1, 0
    target = with_position(robot, np.zeros(robot.state_dim), centre)
    for a in robot.angle_indices:
        target[a] = heading_to(p, centre)
    res = explore.steer(q[None, :], target[None, :], stop)
    qp = int(res.qp_solves.sum())
    if res.num_states[0] <= 1:
        return -1, qp
    edge, arc = result_edge(res, 0), float(res.arc_length[0])
    if cut:
        edge, arc = cut_at_goal(robot, goal, edge, arc)
    end = edge[0][-1]
    if not bool(goal.contains(robot.position(end[None, :]))[0]):
        return -1, qp
    g = tree.add_vertex(end.copy(), i_new, tree.cost(i_new) + arc, edge, True, arc)
    return g, qp


def cut_at_goal(robot: Robot, goal: GoalDisc, edge: Edge, arc: float) -> tuple[Edge, float]:
    """``goal_edge_cut``: the edge up to its first state after the start inside the goal, and its arc.

    Every state kept passed the gate, so the prefix is as safe as the whole.
    The arc is summed again over the prefix step by step, as the steering
    sums it (the core's ``Planner::cut_at_goal``).
    """
    states, inputs, durations = edge
    inside = np.flatnonzero(goal.contains(robot.position(states[1:])))
    if not len(inside) or int(inside[0]) + 1 >= len(states) - 1:
        return edge, arc
    k = int(inside[0]) + 1
    pos = robot.position(states[: k + 1])
    total = 0.0
    for i in range(1, k + 1):
        d = pos[i] - pos[i - 1]
        total += math.sqrt(float(d @ d))
    return (states[: k + 1], inputs[:k], durations[:k]), total


def mark_if_in_goal(tree: SearchTree, robot: Robot, goal: GoalDisc, i: int) -> bool:
    """``goal_any_vertex``: mark vertex ``i`` a solution when its position is in the goal disc.

    Returns whether it was marked; a marked vertex counts in
    :meth:`SearchTree.best_goal` and :meth:`SearchTree.goal_indices` and
    stays in the neighbour index (it is still extended).
    """
    if not bool(goal.contains(robot.position(tree.state(i)[None, :]))[0]):
        return False
    tree.mark_solution(i)
    return True


@dataclass(frozen=True)
class GrowthConfig:
    """The planner parameters one iteration reads (both loops).

    Attributes
    ----------
    range, rewire_factor, goal_bias, goal_extension_range, goal_any_vertex
        The :class:`~cbf_ompl.planning.planner.CBFRRTstar` parameters of those names.
    rewire
        False gives CBF-RRT (no near set, no choose-parent, no rewiring).
    ext_to_goal
        Whether step 8 runs (every variant with ``ext_to_goal="all"``, else only the adaptive one).
    goal
        The goal disc (the problem definition's goal, not the scene's).
    min_extension
        Extensions that move the reference point less than this [m] add no vertex.
    velocity_sample_fraction
        The parameter of that name (:func:`sample_box`).
    informed_fraction, goal_edge_cut
        The :class:`~cbf_ompl.planning.planner.CBFRRTstar` parameters of those
        names (informed sampling; the goal extension ends at its first state in the goal).
    cost, retime_max_subtree
        The parameters of those names: ``"length"`` or ``"arrival_time"``
        costs (the core loop only), and the cap of the rewire rule in time.
    """

    range: float
    rewire_factor: float
    goal_bias: float
    goal_extension_range: float
    goal_any_vertex: bool
    rewire: bool
    ext_to_goal: bool
    goal: GoalDisc
    min_extension: float = 0.0
    velocity_sample_fraction: float = 1.0
    informed_fraction: float = 0.0
    goal_edge_cut: bool = False
    cost: str = "length"
    retime_max_subtree: int = 1000


@dataclass
class Slice:
    """What a loop's :meth:`run` did.

    Attributes
    ----------
    iterations
        Whole iterations run.
    solutions
        ``(vertex, iteration, tree_size)`` of every vertex that became a
        solution, in order: ``iteration`` counts from the slice's first
        (0-based) and ``tree_size`` is the vertex count just after.
    qp_solves, rewires
        QP solves and rewires of the slice.
    short_extensions
        Extensions dropped by ``min_extension`` (counted by the native core;
        the reference loop reports 0).
    shortcuts
        ``(goal vertex, iteration, vertices reparented)`` of every path
        shortcut walk of the core (``path_shortcut``) that changed the best
        path, after the solutions of the same iteration.
    informed
        Informed samples drawn in the slice.
    held_steerings
        Exploratory steerings of step 4 ended as held at a wall
        (``explore_hold_steps``; counted by the native core, the reference
        loop reports 0).
    """

    iterations: int
    solutions: list[tuple[int, int, int]]
    qp_solves: int
    rewires: int
    short_extensions: int = 0
    shortcuts: list[tuple[int, int, int]] = field(default_factory=list)
    informed: int = 0
    held_steerings: int = 0


class ReferenceLoop:
    """The iteration in Python, step by step over this module's functions.

    The path for robots, barriers and QP backends the native core does not
    implement, and the specification the core's loop is tested against
    (``cbf_ompl/native/src/plan/planner.hpp``). One iteration per
    :meth:`run`, with the caller's stop condition passed into every
    steering call, as numpy steering can take long.
    """

    def __init__(
        self,
        tree: SearchTree,
        explore: ExploratorySteering,
        exact: ExactSteering,
        robot: Robot,
        scene: Scene,
        config: GrowthConfig,
        rng: np.random.Generator,
        sampler: Any,
        si: Any,
    ) -> None:
        # It steers without a clock: planning a moving scene as if static would be unsafe.
        scene.require_static("the numpy reference planner loop (growth.ReferenceLoop)")
        if config.cost != "length":
            # The reference steering has no clock; its bounds are lengths (the core's loop has both).
            raise ParameterError(
                "cost", config.cost, "arrival-time costs need the native core loop (built-in robot and "
                "barriers, an embedded QP backend); the numpy reference loop measures length only"
            )
        self.tree, self.explore, self.exact = tree, explore, exact
        self.robot, self.scene, self.config = robot, scene, config
        self.rng, self.sampler, self.si = rng, sampler, si

    def sampler_changed(self) -> None:
        """The adaptive sampler has new goal trajectories (samples are drawn one by one here)."""

    def run(self, max_iterations: int, seconds: float, stop: Stop = None) -> Slice:
        """One iteration of Algorithm 1 (``max_iterations`` and ``seconds`` only bound it)."""
        c, tree, robot, scene = self.config, self.tree, self.robot, self.scene
        out = Slice(1, [], 0, 0)
        best = tree.best_goal()
        q_s, informed = sample_state(
            self.rng, robot, scene, c.goal, c.goal_bias, self.sampler, self.si, c.velocity_sample_fraction,
            informed_fraction=c.informed_fraction,
            best_cost=tree.cost(best) if best >= 0 else math.inf,
            root=position_of(robot, tree.state(0)),
        )
        out.informed = int(informed)
        ext, out.qp_solves = extend(tree, self.explore, robot, q_s, c.range, stop, c.min_extension)
        if ext is None:
            return out
        interrupted = stop is not None and stop()
        if c.rewire and not interrupted:
            choose_parent(tree, self.exact, robot, ext, c.rewire_factor, c.range, stop)
            out.qp_solves += ext.qp_solves
        i_new = tree.add_vertex(ext.state, ext.parent, ext.cost, ext.edge, False, ext.arc)
        if c.rewire and len(ext.near) and not (stop is not None and stop()):
            out.rewires, qp = rewire(tree, self.exact, i_new, ext, stop)
            out.qp_solves += qp
        if c.goal_any_vertex and mark_if_in_goal(tree, robot, c.goal, i_new):
            out.solutions.append((i_new, 0, len(tree)))
        if c.ext_to_goal and not (stop is not None and stop()):
            g, qp = extend_to_goal(
                tree, self.explore, robot, c.goal, i_new, c.goal_extension_range, stop, c.goal_edge_cut
            )
            out.qp_solves += qp
            if g >= 0:
                out.solutions.append((g, 0, len(tree)))
        return out
