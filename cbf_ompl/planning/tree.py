r"""The planner's search tree, stored and queried by the native core.

:class:`SearchTree` wraps ``cbf_ompl.native._core.Tree`` (C++17,
``cbf_ompl/native/src/tree*.{hpp,cpp}``): structure-of-arrays vertices
(state, parent, cost-to-come, edge arc length, goal flag, children), pooled
compact edges, and nearest / near queries on
a k-d forest over the reference point (the first ``workspace_dim`` state
components), never a scan over every vertex.

Contract (what the planner relies on):

- Vertex ids are dense, ``0..n-1`` in insertion order; the root is 0.
- Goal leaves are never extended, so :meth:`SearchTree.nearest` and
  :meth:`SearchTree.near` do not see them.
- Ties: :meth:`SearchTree.nearest` returns the lowest id among the equally
  near vertices and :meth:`SearchTree.near` lists ascending ids, exactly what
  ``np.argmin`` and ``np.flatnonzero`` over the vertices in id order give.
  Squared distances are the same floating-point numbers as
  ``np.einsum("ij,ij->i", P - q, P - q)`` for a 2-D reference point.
- :meth:`SearchTree.reparent` shifts the cost of the vertex and of every
  descendant by the vertex's change, :math:`c(v) \mathrel{+}= c' - c(j)`.
- Edges are stored compactly: controls and durations, and only the states
  re-integration does not reproduce bit for bit. The core planner registers
  its robot's step function with the tree (``PlannerConfig.compact_edges``);
  :meth:`SearchTree.edge` and :meth:`SearchTree.dense_trajectory` then
  re-integrate from the parent's state. Either way they return exactly the
  states given to :meth:`SearchTree.add_vertex` / :meth:`SearchTree.reparent`
  (without a registered step function, e.g. under the numpy reference loop,
  every state is kept).
- Every vertex carries its arrival time (:attr:`SearchTree.times`): the
  root's is 0, a child's its parent's plus its edge's durations summed one
  by one, ``((t_parent + d_0) + d_1) + ...``. Along a path the times are
  therefore :func:`trajectory_times` of the path's durations,
  ``np.concatenate([[0.0], np.cumsum(durations)])``, bit for bit (the time
  rule of issue 25). :meth:`SearchTree.reparent` sums the times of the
  re-timed subtree again from the new parent's (not a shift). With
  arrival-time costs (:attr:`SearchTree.cost_is_time`, set by the core
  planner for ``cost="arrival_time"``) every cost is that time.
- :attr:`SearchTree.states`, :attr:`SearchTree.costs`, ... are read-only
  zero-copy views. A view stays valid (it keeps its buffer alive) but shows
  the values of the moment it was taken once the tree has grown its
  buffers, so take a fresh view after adding vertices.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..native import _core

__all__ = [
    "Edge",
    "SearchTree",
    "near_radius",
    "trajectory_times",
]

FloatArray = NDArray[np.float64]
#: The counters of the rewire rule in time (``native/src/plan/retime.hpp``).
RETIME_KEYS = ("retime_checks", "retime_edges", "retime_refusals", "retime_cap_refusals")
IntArray = NDArray[np.int64]
#: A dense edge trajectory ``(states (L, n), controls (L-1, m), durations (L-1,))``.
Edge = tuple[FloatArray, FloatArray, FloatArray]


def near_radius(num_vertices: int, dimension: int, rewire_factor: float, max_radius: float) -> float:
    r"""RRT*'s shrinking near radius :math:`r = \min(\lambda(\log n / n)^{1/(d+1)}, \eta)`.

    Parameters
    ----------
    num_vertices
        :math:`n`, the tree size; values below 2 count as 2 (so that
        :math:`\log n > 0`).
    dimension
        :math:`d`, the state dimension.
    rewire_factor
        :math:`\lambda`.
    max_radius
        :math:`\eta`, the steering range.
    """
    # One definition: the core's (plan/planner.hpp), which its planner loop uses.
    return float(_core.near_radius(int(num_vertices), int(dimension), float(rewire_factor), float(max_radius)))


def trajectory_times(durations: FloatArray) -> FloatArray:
    """The time of each state of a trajectory whose first state is at t = 0 (the time rule).

    ``np.concatenate([[0.0], np.cumsum(durations)])``: numpy's cumulative sum
    adds one by one, as the core accumulates the vertex times, so the result
    equals :attr:`SearchTree.times` at the path's vertices bit for bit.
    """
    d = np.asarray(durations, dtype=np.float64).reshape(-1)
    return np.concatenate([[0.0], np.cumsum(d)])


class SearchTree:
    """Vertices, edges and neighbour queries of one CBF-RRT* tree.

    Parameters
    ----------
    state_dim, control_dim
        The robot's state and control dimensions.
    workspace_dim
        Dimension of the reference point (the first state components) the
        neighbour queries use; 2 for the planar robots.
    """

    def __init__(self, state_dim: int, control_dim: int, workspace_dim: int = 2) -> None:
        self._core = _core.Tree(int(state_dim), int(control_dim), int(workspace_dim))
        #: The rewire rule's counters over this tree's life (the core loops add to them; reset by :meth:`clear`).
        self.retime_counts: dict[str, int] = dict.fromkeys(RETIME_KEYS, 0)

    @property
    def native(self) -> object:
        """The core's ``Tree`` (for the core's planner, which grows it in place)."""
        return self._core

    # ------------------------------------------------------------ sizes

    def __len__(self) -> int:
        return len(self._core)

    @property
    def state_dim(self) -> int:
        """Dimension of a vertex state."""
        return int(self._core.state_dim)

    @property
    def workspace_dim(self) -> int:
        """Dimension of the reference point the queries use."""
        return int(self._core.ref_dim)

    def clear(self) -> None:
        """Drop every vertex and edge."""
        self._core.clear()
        self.retime_counts = dict.fromkeys(RETIME_KEYS, 0)

    # ------------------------------------------------------------ edits

    def add_root(self, q: FloatArray) -> int:
        """Add the root (cost 0, no edge) to the empty tree; returns 0."""
        return int(self._core.add_root(np.asarray(q, dtype=np.float64)))

    def add_vertex(self, q: FloatArray, parent: int, cost: float, edge: Edge, is_goal: bool, arc: float) -> int:
        """Append a vertex reached from ``parent`` along ``edge``; returns its id.

        Parameters
        ----------
        q
            The vertex state (the edge's last state).
        parent
            An existing vertex id.
        cost
            Cost-to-come of the new vertex [m].
        edge
            ``(states, controls, durations)`` of the trajectory from the parent.
        is_goal
            Goal leaf (never extended; not in the neighbour index).
        arc
            The edge's arc length [m].
        """
        states, controls, durations = edge
        core = self._core
        return int(core.add_vertex(q, int(parent), float(cost), float(arc), bool(is_goal), states, controls, durations))

    def reparent(self, j: int, parent: int, cost: float, edge: Edge, arc: float) -> None:
        r"""Give vertex ``j`` a new parent and edge; shift its subtree's costs.

        Every descendant :math:`v` of ``j`` (``j`` included) gets
        :math:`c(v) \leftarrow c(v) + (c' - c(j))` (with arrival-time
        costs, :attr:`cost_is_time`, its new time instead). Every arrival
        time of the subtree is summed again from the new parent's by the
        time rule (not shifted), so :meth:`path_times` still holds bit for
        bit. Exact steering ends exactly at ``j``'s state, so the children's
        edges stay attached. Whether the re-timed subtree is still safe is
        the planner's question (the rewire rule, ``native/src/plan/retime.hpp``).

        Raises
        ------
        ValueError
            When ``parent`` is ``j`` or one of its descendants, or ``j`` is the root.
        """
        states, controls, durations = edge
        self._core.reparent(int(j), int(parent), float(cost), float(arc), states, controls, durations)

    # ------------------------------------------------------------ queries

    def nearest(self, point: FloatArray) -> tuple[int, float]:
        """``(id, squared distance)`` of the non-goal vertex nearest to ``point`` (lowest id on ties)."""
        i, d2 = self._core.nearest(np.asarray(point, dtype=np.float64))
        return int(i), float(d2)

    def near(self, point: FloatArray, radius: float) -> tuple[IntArray, FloatArray]:
        """Non-goal vertices within ``radius`` of ``point`` (ascending ids) and their squared distances."""
        return self._core.near(np.asarray(point, dtype=np.float64), float(radius) * float(radius))

    # ------------------------------------------------------------ views

    @property
    def states(self) -> FloatArray:
        """Read-only ``(n, state_dim)`` view of the vertex states."""
        return self._core.states()

    @property
    def parents(self) -> IntArray:
        """Read-only ``(n,)`` view of the parent ids (-1 for the root)."""
        return self._core.parents()

    @property
    def costs(self) -> FloatArray:
        """Read-only ``(n,)`` view of the costs-to-come [m]."""
        return self._core.costs()

    @property
    def times(self) -> FloatArray:
        """Read-only ``(n,)`` view of the arrival times [s] (the root's 0; see the module docstring)."""
        return self._core.times()

    @property
    def cost_is_time(self) -> bool:
        """Whether every cost is the vertex's arrival time (``cost="arrival_time"``)."""
        return bool(self._core.cost_is_time)

    def time(self, i: int) -> float:
        """Arrival time of vertex ``i`` [s]."""
        return float(self._core.time(int(i)))

    def subtree(self, i: int) -> IntArray:
        """Vertex ``i``'s subtree: ``i`` first, then parents before children (breadth first)."""
        return self._core.subtree(int(i))

    def path_times(self, i: int) -> FloatArray:
        """Times of the dense trajectory root -> ``i`` (:func:`trajectory_times` of its durations)."""
        return trajectory_times(self._core.dense_path(int(i))[2])

    @property
    def edge_arcs(self) -> FloatArray:
        """Read-only ``(n,)`` view of the edge arc lengths (0 for the root) [m]."""
        return self._core.arcs()

    @property
    def goal_mask(self) -> NDArray[np.bool_]:
        """Read-only ``(n,)`` view of the goal-leaf flags."""
        return self._core.goal_mask()

    # ------------------------------------------------------------ paths

    def state(self, i: int) -> FloatArray:
        """A copy of vertex ``i``'s state."""
        return np.array(self._core.states()[i])

    def cost(self, i: int) -> float:
        """Cost-to-come of vertex ``i`` [m]."""
        return float(self._core.costs()[i])

    def edge(self, i: int) -> Edge | None:
        """Vertex ``i``'s edge from its parent (re-integrated, owned arrays); None for the root."""
        return self._core.edge(int(i))

    def children(self, i: int) -> IntArray:
        """Children of vertex ``i`` (ascending ids)."""
        return self._core.children(int(i))

    def chain(self, i: int) -> IntArray:
        """Vertex ids from the root to ``i``."""
        return self._core.chain(int(i))

    def dense_trajectory(self, i: int) -> Edge:
        """``(states, controls, durations)`` of the dense trajectory from the root to ``i``."""
        return self._core.dense_path(int(i))

    def dense_states(self, i: int) -> FloatArray:
        """Dense states from the root to ``i`` (the root, then each edge without its first state)."""
        return self._core.dense_path(int(i))[0]

    def goal_indices(self) -> IntArray:
        """Solution vertices (goal leaves and those given to :meth:`mark_solution`), ascending ids."""
        return self._core.goal_ids()

    def mark_solution(self, i: int) -> None:
        """Count ordinary vertex ``i`` as a solution too (it stays extendable and in the index)."""
        self._core.mark_solution(int(i))

    def best_goal(self) -> int:
        """The cheapest solution vertex (lowest id on ties), -1 without one."""
        return int(self._core.best_goal())

    def best_cost(self) -> float:
        """Cost of the cheapest solution vertex; ``inf`` without one."""
        g = self.best_goal()
        return self.cost(g) if g >= 0 else math.inf
