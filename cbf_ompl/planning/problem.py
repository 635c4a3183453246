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
* adds the root from the start state (INVALID_START for a start that is not
  free, INVALID_GOAL for a goal centre that is not free);
* installs path length when the problem has no objective (as og.RRTstar does).

It expects the subclass to set ``si_``, ``scene``, ``robot``, ``goal``,
``_tree``, ``_loop``, ``_default_objective`` and ``_reset_tree()``.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from ompl import base as ob

from . import contract
from ..ompl_edge.problem_goal import goal_disc
from .goal_disc import GoalDisc
from .parameter_base import ParameterBase

__all__ = [
    "ProblemBase",
]

log = logging.getLogger(__name__)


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
            setup's checker changed since construction.
        """
        robot, scene = self.robot, self.scene
        contract.check_metric(self.si_)
        contract.check_setup_scene(self.si_, scene)
        self._use_goal(goal_disc(self.getProblemDefinition().getGoal(), self.si_, robot))
        st = self.getPlannerInputStates().nextStart()
        if st is not None and len(self._tree) == 0:
            q0 = robot.state_from_ompl(st)
            if not bool(scene.is_free(robot.position(q0[None, :]))[0]):
                log.error("%s: invalid start: position %s is not free", self.getName(), q0[:2].tolist())
                return ob.PlannerStatus(ob.PlannerStatus.INVALID_START)
            self._tree.add_root(q0)
        if len(self._tree) == 0:
            log.error("%s: no start state", self.getName())
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_START)
        assert self.goal is not None
        centre = np.asarray(self.goal.center, dtype=float)
        if not bool(scene.is_free(centre[None, :])[0]):
            log.error("%s: invalid goal: the goal centre %s is not free", self.getName(), centre.tolist())
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_GOAL)
        return None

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
