"""The problem a CBF-RRT* planner is given, read from OMPL: start, goal, objective and the setup's checks.

:class:`ProblemBase` sits between :class:`~cbf_ompl.planning.parameter_base.ParameterBase`
and :class:`~cbf_ompl.planning.planner.CBFRRTstar` in one inheritance chain
(a Python class cannot derive from an OMPL class and another Python class,
see DEVELOPERS.md). At the start of every ``solve`` it

* checks that the space's metric and the setup's validity checker still fit
  the planner (:mod:`cbf_ompl.planning.contract`);
* reads the problem definition's goal as a disc in position
  (:func:`~cbf_ompl.ompl_edge.problem_goal.goal_disc`) and restarts the tree
  from its root when the goal changed;
* in a control setup, checks that the setup's control duration admits one
  propagation step (:func:`~cbf_ompl.ompl_edge.control_path.check_control_duration`),
  before any planning rather than when the first path is built;
* adds the root from the start state (INVALID_START for a start that is not
  free, INVALID_GOAL for a goal centre that is not free) and marks it a
  solution when it satisfies the goal (a start inside the goal region: the
  one-state path, cost 0, as og.RRTstar returns);
* installs path length when the problem has no objective (as og.RRTstar does).

It expects the subclass to set ``si_``, ``scene``, ``robot``, ``goal``,
``_tree``, ``_loop``, ``_default_objective``, ``_solve_time``,
``iterations``, ``_report_pending``, ``_reset_tree()`` and
``_note_solution(elapsed, iteration, vertices)``.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import control as oc

from . import contract
from ..geometry import timed
from ..ompl_edge.control_path import check_control_duration
from ..ompl_edge.problem_goal import goal_disc
from .goal_disc import GoalDisc
from .parameter_base import ParameterBase
from .state_io import PlannerStateIO

__all__ = [
    "ProblemBase",
]

log = logging.getLogger(__name__)



def start_free(scene: Any, points: Any) -> Any:
    """Whether each start position is free at t = 0 (moving obstacles where they are then)."""
    if getattr(scene, "is_moving", False):
        pts = np.asarray(points, dtype=float)
        return timed.point_free_at(scene, pts, np.zeros(len(pts)))
    return scene.is_free(points)

class ProblemBase(ParameterBase):
    """Start, goal, objective and setup checks of a CBF-RRT* planner (see the module docstring)."""

    def _ensure_objective(self) -> Any:
        pdef = self.getProblemDefinition()
        if pdef is None:
            return None
        had = pdef.hasOptimizationObjective()
        objective = contract.ensure_objective(pdef, self.si_, self.getName())
        if not had:
            self._default_objective = objective
        return objective

    def _meets_threshold(self, cost: float) -> bool:
        pdef = self.getProblemDefinition()
        return bool(pdef.hasOptimizationObjective() and pdef.getOptimizationObjective().isSatisfied(ob.Cost(cost)))

    def _check_problem(self) -> ob.PlannerStatus | None:
        """Add the root from the start state; INVALID_START / INVALID_GOAL, or None when both are fine.

        Raises
        ------
        ParameterError
            On ``"goal"`` for a goal that is not a disc in position
            (:func:`~cbf_ompl.ompl_edge.problem_goal.goal_disc`), on
            ``"state_space"`` or ``"scene"`` when the space's metric or the
            setup's checker changed since construction, on ``"control
            duration"`` for a control setup whose ``[min, max]`` control
            duration excludes one propagation step.
        """
        robot, scene = self.robot, self.scene
        contract.check_metric(self.si_)
        contract.check_setup_scene(self.si_, scene)
        if isinstance(self.si_, oc.SpaceInformation):
            check_control_duration(self.si_)
        goal = self.getProblemDefinition().getGoal()
        self._use_goal(goal_disc(goal, self.si_, robot))
        st = self.getPlannerInputStates().nextStart()
        if st is not None and len(self._tree) == 0:
            q0 = self._state_io.read(st)
            if not bool(start_free(scene, robot.position(q0[None, :]))[0]):
                log.error("%s: invalid start: position %s is not free", self.getName(), robot.position(q0[None, :])[0].tolist())
                return ob.PlannerStatus(ob.PlannerStatus.INVALID_START)
            self._tree.add_root(q0)
        if len(self._tree) == 0:
            log.error("%s: no start state", self.getName())
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_START)
        self._mark_root_if_in_goal(goal)
        assert self.goal is not None
        centre = np.asarray(self.goal.center, dtype=float)
        if not bool(scene.static_part().is_free(centre[None, :])[0]):
            log.error("%s: invalid goal: the goal centre %s is not free", self.getName(), centre.tolist())
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_GOAL)
        return None

    def _mark_root_if_in_goal(self, goal: Any) -> None:
        """Count the root as a solution when it satisfies the problem definition's goal.

        Otherwise, with ``goal_any_vertex`` False, only extToGoal leaves are
        solutions and a start inside the goal got a path out and back in,
        where og.RRTstar returns a near-zero one (measured in DEVELOPERS.md,
        the row on a start that satisfies the goal). Both loops read the
        tree's solution set.
        """
        if 0 in self._tree.goal_indices():
            return
        scratch = self.si_.allocState()
        self._state_io.write(self._tree.state(0), scratch, 0.0)
        if bool(goal.isSatisfied(scratch)):
            self._tree.mark_solution(0)
            self._note_solution(self._solve_time, self.iterations, len(self._tree))
            # Reported on the first slice (no cost improvement will trigger it).
            self._report_pending = True
            log.info("%s: the start satisfies the goal; the one-state path is a solution", self.getName())

    @property
    def _state_io(self) -> PlannerStateIO:
        """The reader and writer of the setup's states (plain or space-time), made once per space information."""
        io = getattr(self, "_state_io_cache", None)
        if io is None or io[0] is not self.si_:
            io = (self.si_, PlannerStateIO(self.si_, self.robot))
            self._state_io_cache = io
        return io[1]

    def _use_goal(self, disc: GoalDisc) -> None:
        """Aim at ``disc``; a goal that changed since the tree was grown restarts it from its root.

        The tree's goal leaves belong to the old goal; og.RRTstar keeps them
        too, but a solution of the old goal must not be reported for the new.
        """
        if disc == self.goal:
            return
        if self.goal is not None and len(self._tree):
            log.info("%s: the problem's goal changed (%s); the tree restarts from its root", self.getName(), disc)
            root = self._tree.state(0)
            self._reset_tree()
            self._tree.add_root(root)
            self.getProblemDefinition().clearSolutionPaths()
        self.goal = disc
        self._loop = None
