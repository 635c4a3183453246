"""What a planner records of its solutions: :class:`GoalTrajectory` and :class:`GoalRecording`.

:class:`~cbf_ompl.planning.planner.CBFRRTstar` takes its iterations in
slices (:mod:`cbf_ompl.planning.growth`, the native loop); each slice's
counters and new solutions are absorbed here: the first-solution record,
the goal trajectories :math:`\\mathcal{G}` and the adaptive sampler's feed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .adaptive_sampling import AdaptiveSampler
from .problem import ProblemBase

__all__ = ["GoalRecording", "GoalTrajectory"]


@dataclass(frozen=True)
class GoalTrajectory:
    """A goal-reaching trajectory of :math:`\\mathcal{G}`, root to goal leaf, as it was found.

    Attributes
    ----------
    cost
        Its cost (reference-point arc length) at that time [m].
    vertex
        Index of the goal vertex.
    num_states
        Its number of dense integration states at that time; None where no
        adaptive sampler reads them (CBF-RRT*, CBF-RRT: the path is not
        copied out of the tree).

    Notes
    -----
    The dense states themselves are not kept: they were hundreds of kB per
    trajectory on large scenes, and a run records thousands (on the
    5,000-circle field they took the peak memory from about 120 MB to over
    800 MB in 10 s). The adaptive sampler is handed them when the trajectory
    is found; :meth:`~cbf_ompl.planning.tree_planner.TreePlannerBase.vertex_path_states`
    gives the goal vertex's *current* path.
    """

    cost: float
    vertex: int
    num_states: int | None


class GoalRecording(ProblemBase):
    """The solution bookkeeping layer of :class:`~cbf_ompl.planning.planner.CBFRRTstar`.

    A layer of the planner's single inheritance chain (nanobind's
    ``ob.Planner`` takes no mixins beside it): it reads and writes the
    planner's counters (``iterations``, ``qp_solves``, ``rewires``, ...),
    ``goal_trajectories``, ``_tree``, ``_vss``, ``_loop`` and ``adaptive``.
    """

    _tree: Any
    _vss: Any
    _loop: Any

    def _absorb(self, part: Any, elapsed: float) -> None:
        """Counters and solutions of one slice of iterations."""
        first = self.iterations
        self.iterations += part.iterations
        self.qp_solves += part.qp_solves
        self.rewires += part.rewires
        self.informed_samples += part.informed
        self.short_extensions += part.short_extensions
        self.held_steerings += part.held_steerings
        if not part.solutions and not part.shortcuts:
            return
        goal_mask = self._tree.goal_mask
        for vertex, offset, size in part.solutions:
            self._note_solution(elapsed, first + offset, size)
            if vertex < len(goal_mask) and goal_mask[vertex]:
                self._record_goal_trajectory(vertex, fed=getattr(self._loop, "feeds_sampler", False))
        # The core's shortcut walks (path_shortcut): the shortened best path joins G.
        for vertex, _, count in part.shortcuts:
            self.shortcuts += count
            self._record_goal_trajectory(vertex)

    def _note_solution(self, elapsed: float, iteration: int, vertices: int) -> None:
        """Record the first-solution time, vertices and iteration (once)."""
        if self.first_solution_time is None:
            self.first_solution_time = elapsed
            self.first_solution_vertices = vertices
            self.first_solution_iteration = iteration

    def _record_goal_trajectory(self, g: int, fed: bool = False) -> None:
        """Add goal vertex ``g``'s current path to :math:`\\mathcal{G}` (and the adaptive sampler).

        ``fed``: the core has added it to the sampler already (its goal
        leaves, with the core's cross-entropy sampler). Only the adaptive
        sampler reads the dense states: otherwise the path is not copied out
        of the tree (thousands of goal leaves a run, a thousand states each
        late in it) and ``num_states`` is None.
        """
        vss = self._vss
        cost = self._tree.cost(g)
        if fed or not (self.adaptive and isinstance(vss, AdaptiveSampler)):
            self.goal_trajectories.append(GoalTrajectory(cost, g, None))
            return
        states = self._tree.dense_states(g)
        gt = GoalTrajectory(cost, g, len(states))
        self.goal_trajectories.append(gt)
        vss.add_goal_trajectory(states, gt.cost)
        if self._loop is not None:
            self._loop.sampler_changed()
