"""The OMPL edge of a tree planner: tree access, planner data and solution paths.

:class:`TreePlannerBase` is the ``ob.Planner`` base of
:class:`~cbf_ompl.planning.planner.CBFRRTstar`. It turns the planner's
:class:`~cbf_ompl.planning.tree.SearchTree` into what users and OMPL read: copies of
the tree arrays, an ``ob.PlannerData``, dense solution trajectories, and the
solution path reported to the problem definition (``og.PathGeometric`` in a
geometric setup, ``oc.PathControl`` with the steering's inputs and step
durations in a control setup).

**What is reported (OMPL's contract, issue 21).** Before a path goes to the
problem definition it is checked as OMPL would:

* every state passes the setup's ``si.isValid``, unless the installed
  checker is the planner's own scene's
  (:func:`~cbf_ompl.planning.contract.own_checker`, by identity: the
  steering already guarantees it, so the fast path stays fast);
* an exact path's last state satisfies ``pdef.getGoal().isSatisfied``;
* in a moving scene's control setup, every control replays as
  ``oc.PathControl::check`` replays it, at the path's own times
  (:func:`~cbf_ompl.ompl_edge.control_path.first_unreplayed_state`): those
  times may be later than the tree's (:mod:`cbf_ompl.ompl_edge.control_path`).

A goal vertex whose path fails either check is never reported: it is
remembered as rejected at its current cost (a cheaper path to it, after
rewiring, is checked afresh), logged once per tree as a warning, and the
next cheapest goal vertex is tried. Without an accepted goal vertex the
nearest vertex is reported as an approximate solution, cut before its first
state that ``si.isValid`` rejects. The reported cost is the objective's cost
of the reported path (``path.cost(objective)``).

It expects the subclass to set ``si_`` (the space information), ``scene``,
``robot``, ``goal`` (a :class:`~cbf_ompl.planning.goal_disc.GoalDisc` or None),
``_is_control``, ``_tree`` (a :class:`~cbf_ompl.planning.tree.SearchTree`),
``_reported`` and ``_reported_path`` (both None on a fresh tree),
``_reported_vertex`` (-1), ``_reported_cost`` (inf) and ``_rejected`` (empty).
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from ompl import base as ob
from ompl import control as oc
from ompl import geometric as og

from . import contract
from .goal_disc import GoalDisc
from ..ompl_edge.control_path import build_control_path, first_unreplayed_state
from ..ompl_edge.spacetime import is_space_time, path_times, write_state
from .growth import COST_EPS
from .path_end import trim_final_turn
from .tree import Edge, SearchTree, trajectory_times

__all__ = [
    "TreePlannerBase",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

# Goal vertices tried in one report when the setup's checks reject the cheapest.
_MAX_CANDIDATES = 16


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

    def tree_times(self) -> FloatArray:
        """``(V,)`` arrival time of each vertex [s] (the root's 0; :mod:`cbf_ompl.planning.tree`'s time rule)."""
        return np.array(self._tree.times)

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
        times = self.tree_times()
        # PlannerDataVertex keeps a raw pointer and PlannerData indexes
        # vertices by that pointer: a state freed by Python before the next
        # allocation is reused, and the vertex is silently merged. So every
        # state stays alive until decoupleFromPlanner() has deep-copied them.
        keep = []
        for i in range(len(states)):
            st = self.si_.allocState()
            keep.append(st)
            self._state_io.write(states[i], st, float(times[i]))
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

    def _goal_disc(self) -> GoalDisc:
        """The goal the tree was grown for (the scene's before the first solve)."""
        goal = getattr(self, "goal", None)
        if goal is not None:
            return goal
        return GoalDisc(tuple(float(v) for v in self.scene.goal), float(self.scene.goal_radius), "scene")

    def _is_rejected(self, vertex: int) -> bool:
        cost = self._rejected.get(vertex)
        return cost is not None and cost == self._tree.cost(vertex)

    def best_goal_vertex(self) -> int:
        """The cheapest goal vertex (lowest id on ties) whose path was not rejected by the setup's checks; -1 if none."""
        tree = self._tree
        best = tree.best_goal()
        if best < 0 or not self._rejected or not self._is_rejected(best):
            return best
        costs = tree.costs
        keep = [int(i) for i in tree.goal_indices() if not self._is_rejected(int(i))]
        return min(keep, key=lambda i: (costs[i], i)) if keep else -1

    def _solution_end(self) -> tuple[int, bool, float]:
        """``(vertex, approximate, goal distance)`` of the path to report.

        The cheapest accepted goal vertex when there is one; otherwise the
        non-goal vertex nearest to the goal centre (lowest id on ties, from
        the neighbour index), with its distance to the goal disc.
        """
        best = self.best_goal_vertex()
        if best >= 0:
            return best, False, 0.0
        goal = self._goal_disc()
        i, _ = self._tree.nearest(np.asarray(goal.center, dtype=float))
        return i, True, goal.gap(self._position(self._tree.state(i)))

    def _position(self, q: FloatArray) -> FloatArray:
        return np.asarray(self.robot.position(np.asarray(q, dtype=float)[None, :])[0], dtype=float)

    def _report(self, ptc: Any = None) -> ob.PlannerStatus:
        """Hand the best goal vertex whose path passes the setup's checks to the problem definition.

        Up to :data:`_MAX_CANDIDATES` goal vertices are checked, cheapest
        first. Once ``ptc`` (the termination condition, when given) holds and
        an exact solution is already reported, no further candidate is
        checked after a rejected one: each check may replay a whole control
        path through the propagator (moving scenes), and ``solve`` must return
        promptly. Unchecked candidates stay for later reports
        (:meth:`solution_vertex` checks every one).
        """
        pdef = self.getProblemDefinition()
        for _ in range(_MAX_CANDIDATES):
            best, approx, diff = self._solution_end()
            key = diff if approx else self._tree.cost(best)
            rep = self._reported
            better = (
                rep is None
                or not pdef.hasSolution()
                or (rep[0] and not approx)
                or (rep[0] == approx and key < rep[1] - COST_EPS)
            )
            if not better:
                break
            checked = self._checked_path(self._build_path(best), best, approx)
            if checked is None:
                if approx or (ptc is not None and ptc() and rep is not None and not rep[0]):
                    break
                continue  # that goal vertex is rejected now: the next one
            path, diff = checked
            pdef.clearSolutionPaths()
            pdef.addSolutionPath(path, approx, diff, self.getName())
            self._reported = (approx, diff if approx else key)
            self._reported_path = path
            self._reported_vertex = best
            self._reported_cost = math.inf if approx else self._objective_cost(path)
            log.debug("%s: reported %s solution, key %.4f", self.getName(), "approximate" if approx else "exact", key)
            break
        if self._reported is None:
            return ob.PlannerStatus(ob.PlannerStatus.TIMEOUT)
        return ob.PlannerStatus(True, bool(self._reported[0]))

    def _checked_path(self, path: Any, vertex: int, approx: bool) -> tuple[Any, float] | None:
        """``(path, goal distance)`` as it may be reported, or None (see the module docstring)."""
        si = self.si_
        n = int(path.getStateCount())
        bad = contract.first_invalid_state(si, self.scene, self.robot, path)
        if self._is_control and is_space_time(si.getStateSpace()):
            # Moving scenes: the path's times may differ from the tree's (control_path.py), so
            # its motion must replay through the propagator at its own times.
            bad = min(bad if bad is not None else n, first_unreplayed_state(si, path))
            bad = None if bad >= n else bad
        if not approx:
            if bad is not None:
                self._reject(
                    vertex, f"its state {bad} of {n} fails the setup's validity checker or OMPL's replay "
                    "(si.isValid, PathControl::check)",
                )
                return None
            if not self.getProblemDefinition().getGoal().isSatisfied(path.getState(n - 1)):
                self._reject(vertex, "its last state does not satisfy the problem definition's goal")
                return None
            return path, 0.0
        if bad == 0:
            log.error("%s: the start state fails the setup's validity checker; nothing reported", self.getName())
            return None
        if bad is not None:
            path = self._prefix(path, bad)
        last = self._state_io.read(path.getState(int(path.getStateCount()) - 1))
        return path, self._goal_disc().gap(self._position(last))

    def _prefix(self, path: Any, k: int) -> Any:
        """The first ``k`` states of ``path`` (with their controls in a control path), a new path."""
        si = self.si_
        if self._is_control:
            out = oc.PathControl(si)
            out.append(path.getState(0))
            for i in range(1, k):
                out.append(path.getState(i), path.getControl(i - 1), path.getControlDuration(i - 1))
            return out
        out = og.PathGeometric(si)
        for i in range(k):
            out.append(path.getState(i))
        return out

    def _reject(self, vertex: int, why: str) -> None:
        """Never report ``vertex``'s current path; log the first rejection of a tree as a warning."""
        self._rejected[vertex] = self._tree.cost(vertex)
        level = logging.DEBUG if len(self._rejected) > 1 else logging.WARNING
        log.log(
            level,
            "%s: goal vertex %d (cost %.4f) is not reported: %s; further rejections are logged at DEBUG",
            self.getName(), vertex, self._tree.cost(vertex), why,
        )

    def _objective_cost(self, path: Any) -> float:
        """The problem's objective's cost of ``path`` (a control path through ``asGeometric``)."""
        pdef = self.getProblemDefinition()
        if not pdef.hasOptimizationObjective():
            return math.nan
        geometric = path.asGeometric() if self._is_control else path
        return float(geometric.cost(pdef.getOptimizationObjective()).value())

    @property
    def reported_cost(self) -> float:
        """The objective's cost of the exact path last reported to the problem definition (``inf`` without one)."""
        return self._reported_cost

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
        if is_space_time(si.getStateSpace()):
            # Moving scenes: each state's time from the durations (the design's sequential rule).
            for q, t in zip(states, path_times(durations), strict=True):
                write_state(robot, q, t, scratch)
                path.append(scratch)
            return path
        for q in states:
            path.append(ompl_state(q))
        return path

    def _cost_threshold_met(self) -> bool:
        """Whether the reported path satisfies the objective's cost threshold (as og.RRTstar stops).

        The objective's own cost of the reported path decides (the tree's
        arc length equals the path-length objective only where OMPL's
        distance is the position distance).
        """
        pdef = self.getProblemDefinition()
        if self._reported is None or self._reported[0] or not pdef.hasOptimizationObjective():
            return False
        return bool(pdef.getOptimizationObjective().isSatisfied(ob.Cost(self._reported_cost)))

    def solution_vertex(self) -> int:
        """The vertex whose path is the solution: the cheapest accepted goal vertex, else the one nearest the goal.

        The same choice the report to the problem definition makes (goal
        vertices whose paths fail the setup's checks are skipped, including
        ones no report has checked yet); -1 without a tree. Post-processing
        (simplification) should start here.
        """
        if len(self._tree) == 0:
            return -1
        # The report checks at most _MAX_CANDIDATES goal vertices at a time, so
        # goal vertices may remain that no report has checked yet: check them
        # here (each failure is remembered as rejected, so this ends).
        while True:
            vertex, approx, _ = self._solution_end()
            if approx or self._checked_path(self._build_path(vertex), vertex, False) is not None:
                return vertex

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
            self._state_io.write(q, scratch)
            return bool(goal.isSatisfied(scratch))

        return trim_final_turn(self.robot, states, inputs, durations, satisfied)

    def dense_solution_times(self, i: int) -> FloatArray:
        """The time of each state of :meth:`dense_solution` ``(i)`` [s], the start at 0.

        :func:`~cbf_ompl.planning.tree.trajectory_times` of its durations
        (``np.concatenate([[0], np.cumsum(durations)])``), which equals the
        core's vertex times (:meth:`tree_times`) at the path's vertices bit
        for bit; the last entry is the arrival time (with
        ``cost="arrival_time"``, the vertex's cost, unless a final turn on
        the spot was trimmed).
        """
        return trajectory_times(self.dense_solution(i)[2])

    def solution_times(self) -> FloatArray | None:
        """The times of :meth:`solution_trajectory`'s states [s]; None without a tree."""
        if len(self._tree) == 0:
            return None
        return self.dense_solution_times(self.solution_vertex())

    def solution_trajectory(self) -> Edge | None:
        """Dense ``(states, inputs, durations)`` of the best solution (as :meth:`solution_states`)."""
        if len(self._tree) == 0:
            return None
        return self.dense_solution(self.solution_vertex())

    def solution_states(self) -> FloatArray | None:
        """Dense states of the best solution (exact if any, else approximate); None without a tree."""
        if len(self._tree) == 0:
            return None
        return self.dense_solution(self.solution_vertex())[0]
