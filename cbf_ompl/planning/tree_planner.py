"""The OMPL edge of a tree planner: tree access, planner data and solution paths.

:class:`TreePlannerBase` is the ``ob.Planner`` base of
:class:`~cbf_ompl.planning.planner.CBFRRTstar`. It turns the planner's
:class:`~cbf_ompl.planning.tree.SearchTree` into what users and OMPL read: copies of
the tree arrays, an ``ob.PlannerData``, dense solution trajectories, and the
solution path reported to the problem definition (``og.PathGeometric`` in a
geometric setup, ``oc.PathControl`` with the steering's inputs and step
durations in a control setup).

It expects the subclass to set ``si_`` (the space information), ``scene``,
``robot``, ``_is_control``, ``_tree`` (a :class:`~cbf_ompl.planning.tree.SearchTree`),
``_reported`` and ``_reported_path`` (both None on a fresh tree).
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from ompl import base as ob
from ompl import geometric as og

from ..ompl_edge.control_path import build_control_path
from .growth import COST_EPS
from .path_end import trim_final_turn
from .tree import Edge, SearchTree

__all__ = [
    "TreePlannerBase",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


class TreePlannerBase(ob.Planner):
    """Tree access and solution output shared by the CBF-RRT* variants (see the module docstring)."""

    _tree: SearchTree

    # ------------------------------------------------------------ tree access

    def vertex_path_states(self, vertex: int) -> FloatArray:
        """Dense states from the root to ``vertex`` in the current tree (a copy)."""
        return self._tree.dense_states(int(vertex))

    def tree_states(self) -> FloatArray:
        """``(V, n)`` copy of the vertex states."""
        return np.array(self._tree.states)

    def tree_parents(self) -> NDArray[np.int64]:
        """``(V,)`` parent indices (-1 for the root)."""
        return np.array(self._tree.parents)

    def tree_costs(self) -> FloatArray:
        """``(V,)`` cost-to-come of each vertex [m]."""
        return np.array(self._tree.costs)

    def tree_goal_mask(self) -> NDArray[np.bool_]:
        """``(V,)`` which vertices are goal leaves."""
        return np.array(self._tree.goal_mask)

    def edge_arc_lengths(self) -> FloatArray:
        """``(V,)`` arc length of each vertex's edge from its parent (0 for the root)."""
        return np.array(self._tree.edge_arcs)

    def edge_trajectory(self, i: int) -> Edge | None:
        """``(states, inputs, durations)`` of vertex ``i``'s edge from its parent; None for the root.

        Raises
        ------
        IndexError
            For a vertex id outside ``[0, V)``.
        """
        return self._tree.edge(i)

    def planner_data(self) -> ob.PlannerData:
        """An ``ob.PlannerData`` of the tree built from Python (vertices and parent edges).

        The start vertex is added with ``addStartVertex`` and goal leaves
        with ``addGoalVertex``; vertex ``i`` of the tree is vertex ``i`` of
        the data.
        """
        pd = ob.PlannerData(self.si_)
        states, parents, goal = self._tree.states, self._tree.parents, self._tree.goal_mask
        # PlannerDataVertex keeps a raw pointer and PlannerData indexes
        # vertices by that pointer: a state freed by Python before the next
        # allocation is reused, and the vertex is silently merged. So every
        # state stays alive until decoupleFromPlanner() has deep-copied them.
        keep = []
        for i in range(len(states)):
            st = self.si_.allocState()
            keep.append(st)
            self.robot.state_to_ompl(states[i], st)
            vtx = ob.PlannerDataVertex(st, 0)
            if i == 0:
                pd.addStartVertex(vtx)
            elif goal[i]:
                pd.addGoalVertex(vtx)
            else:
                pd.addVertex(vtx)
        for i in range(1, len(states)):
            pd.addEdge(int(parents[i]), i)
        pd.decoupleFromPlanner()
        del keep
        return pd

    # ------------------------------------------------------------ solutions

    def _solution_end(self) -> tuple[int, bool, float]:
        """``(vertex, approximate, goal distance)`` of the path to report.

        The cheapest goal leaf (lowest id on ties) when there is one;
        otherwise the vertex nearest to the goal centre (lowest id on ties,
        from the neighbour index), with its distance to the goal disc.
        """
        best = self._tree.best_goal()
        if best >= 0:
            return best, False, 0.0
        i, d2 = self._tree.nearest(np.asarray(self.scene.goal, dtype=float))
        return i, True, math.sqrt(d2) - self.scene.goal_radius

    def _report(self) -> ob.PlannerStatus:
        pdef = self.getProblemDefinition()
        best, approx, dist = self._solution_end()
        diff = max(0.0, dist) if approx else 0.0
        key = diff if approx else self._tree.cost(best)
        rep = self._reported
        better = (
            rep is None
            or not pdef.hasSolution()
            or (rep[0] and not approx)
            or (rep[0] == approx and key < rep[1] - COST_EPS)
        )
        if better:
            path = self._build_path(best)
            pdef.clearSolutionPaths()
            pdef.addSolutionPath(path, approx, diff, self.getName())
            self._reported = (approx, key)
            self._reported_path = path
            log.debug("%s: reported %s solution, key %.4f", self.getName(), "approximate" if approx else "exact", key)
        return ob.PlannerStatus(True, bool(self._reported[0] if self._reported is not None else approx))

    def _build_path(self, i: int) -> Any:
        si, robot = self.si_, self.robot

        # One scratch state: the paths copy what they are given.
        scratch = si.allocState()

        def ompl_state(q: FloatArray) -> Any:
            robot.state_to_ompl(q, scratch)
            return scratch

        states, inputs, durations = self.dense_solution(i)
        if self._is_control:
            # Whole propagation steps that replay through the setup's propagator.
            get = getattr(self, "get_param", None)
            step = get("time_step") if get is not None else None
            return build_control_path(si, robot, states, inputs, durations, step)
        path = og.PathGeometric(si)
        for q in states:
            path.append(ompl_state(q))
        return path

    def _cost_threshold_met(self) -> bool:
        """Whether the reported path satisfies the objective's cost threshold (as og.RRTstar stops).

        The tree's cost is the reference point's arc length; it equals the
        path-length objective for the single integrator and the unicycle
        setups and bounds it from below otherwise, so the objective's own
        cost of the reported path decides.
        """
        pdef = self.getProblemDefinition()
        path = self._reported_path
        if path is None or self._reported is None or self._reported[0] or not pdef.hasOptimizationObjective():
            return False
        obj = pdef.getOptimizationObjective()
        if not obj.isSatisfied(ob.Cost(self._tree.best_cost())):
            return False
        geometric = path.asGeometric() if self._is_control else path
        return bool(obj.isSatisfied(geometric.cost(obj)))

    def dense_solution(self, i: int) -> Edge:
        """Dense ``(states, inputs, durations)`` from the root to vertex ``i``, as a reported path ends.

        A trailing turn on the spot is dropped when the state it starts
        from satisfies the problem definition's goal
        (:func:`cbf_ompl.planning.path_end.trim_final_turn`): the goal is
        reached there, and the length is unchanged.
        """
        states, inputs, durations = self._tree.dense_trajectory(int(i))
        pdef = self.getProblemDefinition()
        goal = pdef.getGoal() if pdef is not None else None
        if goal is None:
            return states, inputs, durations
        scratch = self.si_.allocState()

        def satisfied(q: FloatArray) -> bool:
            self.robot.state_to_ompl(q, scratch)
            return bool(goal.isSatisfied(scratch))

        return trim_final_turn(self.robot, states, inputs, durations, satisfied)

    def solution_trajectory(self) -> Edge | None:
        """Dense ``(states, inputs, durations)`` of the best solution (as :meth:`solution_states`)."""
        if len(self._tree) == 0:
            return None
        return self.dense_solution(self._solution_end()[0])

    def solution_states(self) -> FloatArray | None:
        """Dense states of the best solution (exact if any, else approximate); None without a tree."""
        if len(self._tree) == 0:
            return None
        return self.dense_solution(self._solution_end()[0])[0]
