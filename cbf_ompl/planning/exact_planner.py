r"""The paper's baseline "CLF-CBF-QP exact motion planner" (Fig. 3a) as an OMPL planner.

:class:`ExactCLFCBFQP` runs one exact CLF-CBF-QP steering
(:class:`~cbf_ompl.steering.ExactSteering`, §III-C-1) from the start towards
the centre of the problem definition's goal (read as CBF-RRT* reads it,
:func:`~cbf_ompl.ompl_edge.problem_goal.goal_disc`): each step solves

.. math:: \min_u \|u\|^2 + w_\delta \delta^2 \quad \text{s.t.} \quad
          L_f V + L_g V u + c_3 V \le \delta, \quad \text{HOCBF rows},

integrated through the safety gate. It succeeds when the trajectory enters
the goal disc (the path is cut at the first state inside it), every state
passes the setup's ``si.isValid`` (checked when the checker is not the
planner's own scene's, :func:`~cbf_ompl.planning.contract.own_checker`) and
the last state satisfies ``pdef.getGoal().isSatisfied``; it fails
otherwise, when the CLF-CBF-QP gets stuck in a local solution behind an
obstacle, runs out of its step budget or is interrupted. No tree, no
sampling: it is the planner that sampling-based planning improves on.

Its parameters default to the paper's setting (Example 1: the paper's CLF,
:math:`c_3 = 1`, :math:`\alpha_1(h) = h`, slack weight 1, :math:`u_{ref} = 0`;
:math:`\Delta t = 0.1` s of the authors' code). For OMPL's ``plan``/``bench``
machinery it offers the same read-out as :class:`~cbf_ompl.planning.planner.CBFRRTstar`
(``statistics``, ``progress_ompl``, ``solution_trajectory``, a two-vertex
"tree"). ``solve`` never lets an exception escape: it reports ``CRASH``.
A failure is reported as an approximate solution (the trajectory up to where
it stopped, cut before its first state ``si.isValid`` rejects), so the run is
recorded as unsolved, not as a crash. A goal it cannot read is
``UNRECOGNIZED_GOAL_TYPE`` with the typed error in :attr:`last_error`, as
for CBF-RRT*.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from ompl import base as ob
from ompl import geometric as og

from . import contract
from ..exceptions import CbfOmplError
from .goal_disc import GoalDisc
from ..ompl_edge.problem_goal import goal_disc
from .planner import CBFRRTstar, ParamSpec, steering_settings
from .presets import paper_clf_robot, preset_values
from .reference_point import heading_to, position_of, with_position
from ..robots import Robot
from ..geometry.scene import Scene
from ..steering import ExactSteering, SteerStatus

__all__ = ["ExactCLFCBFQP"]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
Edge = tuple[FloatArray, FloatArray, FloatArray]

# The paper's values (cbf_ompl.planning.presets), the defaults of this planner's steering parameters.
_PAPER = preset_values("paper")


class ExactCLFCBFQP(ob.Planner):
    """One CLF-CBF-QP steering from the start to the goal centre (geometric setups).

    Parameters
    ----------
    si
        The geometric setup's ``ob.SpaceInformation``.
    scene, robot
        The problem's obstacles and robot; the goal is the problem
        definition's (a disc in position, as for CBF-RRT*).
    name
        Planner name, default ``"ExactCLFCBFQP"``.
    **params
        See :attr:`PARAMS`; ``max_iterations`` is accepted and ignored (the
        planner makes one attempt), so the registry's common parameters apply.

    Raises
    ------
    ParameterError
        For an argument of the wrong type, a scene that is not the setup's
        checker's (:func:`~cbf_ompl.planning.contract.check_setup_scene`),
        an unknown parameter or an invalid value.
    """

    #: name -> spec; values outside a spec raise ParameterError.
    PARAMS: ClassVar[dict[str, ParamSpec]] = {
        # Checked by SteeringSettings through set_param (cbf_ompl.planning.planner.STEERING_PARAMS).
        "time_step": ParamSpec(_PAPER["time_step"], suggested="0.01:0.01:0.2"),
        "alpha1": ParamSpec(_PAPER["alpha1"], suggested="0.1:0.1:20.0"),
        "clf_rate": ParamSpec(_PAPER["clf_rate"], suggested="0.5:0.5:10.0"),
        "slack_weight": ParamSpec(_PAPER["slack_weight"], suggested="1:10:1e4"),
        "clf": ParamSpec("paper", kind="str", suggested="robot,paper", choices=("robot", "paper")),
        # 3,000 steps of 0.1 s: 300 s at most, ten times the 17 m scene at 1 m/s.
        "max_steps": ParamSpec(3000, 1, 10**7, "100:100:10000", kind="int"),
        "tolerance": ParamSpec(0.1, 0.0, math.inf, "0.01:0.01:0.5", open_low=True),
        "max_iterations": ParamSpec(0, 0, 10**12, "0:100:100000", kind="int"),
    }

    def __init__(self, si: Any, scene: Scene, robot: Robot, *, name: str = "ExactCLFCBFQP", **params: Any) -> None:
        contract.check_planner_arguments(si, scene, robot, name)
        contract.check_setup_scene(si, scene)
        super().__init__(si, name)
        self.si_ = si  # the protected si_ is not reachable from Python
        self.scene = scene
        self.robot = robot
        self._values: dict[str, Any] = {k: spec.default for k, spec in self.PARAMS.items()}
        for key, value in params.items():
            self.set_param(key, value)
        self._reset()

    # ------------------------------------------------------------ parameters
    set_param = CBFRRTstar.set_param  # the same validation (one definition)
    get_param = CBFRRTstar.get_param

    def settings(self) -> dict[str, Any]:
        """All parameter values."""
        return dict(self._values)

    # ------------------------------------------------------------ lifecycle
    def clear(self) -> None:
        """Forget the last attempt."""
        super().clear()
        self._reset()

    def _reset(self) -> None:
        self._edge: Edge | None = None
        self._start: FloatArray | None = None
        self._reached = False
        self._status: SteerStatus | None = None
        #: The goal of the last attempt (the problem definition's); None before.
        self.goal: GoalDisc | None = None
        #: Why the last solve refused the problem (a typed error), or None.
        self.last_error: CbfOmplError | None = None
        self._time = 0.0
        self.qp_solves = 0
        self.progress: list[dict[str, float]] = []
        # Read by set_param's relative-degree check and steering rebuild.
        self._explore = self._exact = self._shortcutter = self._vss = None

    @property
    def sampler(self) -> None:
        """No adaptive sampler."""
        return None

    # ------------------------------------------------------------ solve
    # The same guard as CBFRRTstar's: _solve's exceptions become CRASH (an
    # escaping one would abort OMPL's Benchmark).
    solve = CBFRRTstar.solve

    def _steering(self) -> ExactSteering:
        v = self._values
        robot = paper_clf_robot(self.robot) if v["clf"] == "paper" else self.robot
        return ExactSteering(
            robot,
            self.scene.barriers(),
            # The paper's alpha2 for every robot (the table has no alpha2; the robot's default would apply).
            steering_settings({"alpha2": _PAPER["alpha2"], **v}, robot),
            max_steps=v["max_steps"],
            tolerance=v["tolerance"],
            progress_window=0,  # the paper's planner runs until stuck or out of budget
            connect_on_stall=False,
        )

    def _goal_target(self, q0: FloatArray, goal: GoalDisc) -> FloatArray:
        centre = np.asarray(goal.center, dtype=float)
        target = with_position(self.robot, np.zeros(self.robot.state_dim), centre)
        for a in self.robot.angle_indices:
            target[a] = heading_to(position_of(self.robot, q0), centre)
        return target

    def _read_goal(self) -> GoalDisc:
        """The problem definition's goal as a disc; a changed goal forgets the last attempt."""
        disc = goal_disc(self.getProblemDefinition().getGoal(), self.si_, self.robot)
        if disc != self.goal:
            self._edge = None
            self.goal = disc
        return disc

    def _solve(self, ptc: Any) -> ob.PlannerStatus:
        self.last_error = None
        try:
            goal = self._read_goal()
        except CbfOmplError as e:
            self.last_error = e
            return contract.refusal_status(self.getName(), e)
        if self._edge is not None:
            return self._report()
        st = self.getPlannerInputStates().nextStart()
        if st is None:
            log.error("%s: no start state", self.getName())
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_START)
        q0 = self.robot.state_from_ompl(st)
        if not bool(self.scene.is_free(self.robot.position(q0[None, :]))[0]):
            log.error("%s: invalid start: position %s is not free", self.getName(), self.robot.position(q0[None, :])[0].tolist())
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_START)
        t0 = time.perf_counter()
        self.progress.append({"time": 0.0, "vertices": 1.0, "best_cost": math.inf, "iterations": 0.0})
        res = self._steering().steer(q0[None, :], self._goal_target(q0, goal)[None, :], ptc)
        self.qp_solves = int(res.qp_solves.sum())
        n = int(res.num_states[0])
        states, inputs, durations = res.states[0, :n], res.inputs[0, : n - 1], res.durations[0, : n - 1]
        inside = np.flatnonzero(goal.contains(self.robot.position(states)))
        if len(inside):
            k = int(inside[0])  # cut at the first state in the goal disc
            states, inputs, durations = states[: k + 1], inputs[:k], durations[:k]
        self._start = q0
        self._edge = (states.copy(), inputs.copy(), durations.copy())
        self._reached = self._accepted(bool(len(inside)))
        self._status = SteerStatus(int(res.status[0]))
        self._time = time.perf_counter() - t0
        cost = self.best_cost
        self.progress.append({"time": self._time, "vertices": 2.0, "best_cost": cost, "iterations": 1.0})
        log.info("%s: %s after %d steps (%s)", self.getName(), "reached the goal" if self._reached else "failed",
                 n - 1, self._status.name)
        return self._report()

    def _path(self) -> Any:
        """The attempt as an ``og.PathGeometric``."""
        assert self._edge is not None
        path = og.PathGeometric(self.si_)
        s = self.si_.allocState()
        for q in self._edge[0]:
            self.robot.state_to_ompl(q, s)
            path.append(s)  # the path copies the state
        return path

    def _accepted(self, inside: bool) -> bool:
        """Whether the attempt is exact under the setup's checks; cuts it before its first state ``si.isValid`` rejects.

        True only when it entered the goal disc, every state passes
        ``si.isValid`` and the last one satisfies the problem definition's
        goal (the contract CBF-RRT*'s report keeps).
        """
        assert self._edge is not None
        path = self._path()
        bad = contract.first_invalid_state(self.si_, self.scene, self.robot, path)
        if bad is not None:
            log.warning("%s: state %d of the attempt fails the setup's validity checker (si.isValid); "
                        "the path is cut before it and is not exact", self.getName(), bad)
            # bad >= 1: OMPL's nextStart() skips starts that si.isValid rejects.
            states, inputs, durations = self._edge
            self._edge = (states[:bad], inputs[: bad - 1], durations[: bad - 1])
            return False
        if not inside:
            return False
        if not self.getProblemDefinition().getGoal().isSatisfied(path.getState(int(path.getStateCount()) - 1)):
            log.warning("%s: the attempt's last state does not satisfy the problem definition's goal; "
                        "it is not exact", self.getName())
            return False
        return True

    def _report(self) -> ob.PlannerStatus:
        assert self._edge is not None and self.goal is not None
        pdef = self.getProblemDefinition()
        path = self._path()
        end = self.robot.position(self._edge[0][-1:])[0]
        diff = 0.0 if self._reached else self.goal.gap(np.asarray(end, dtype=float))
        pdef.clearSolutionPaths()
        pdef.addSolutionPath(path, not self._reached, diff, self.getName())
        return ob.PlannerStatus(True, not self._reached)

    # ------------------------------------------------------------ read-out (as CBFRRTstar)
    @property
    def best_cost(self) -> float:
        """Arc length of the reference point to the goal [m]; ``inf`` when it failed."""
        if not self._reached or self._edge is None:
            return math.inf
        points = self.robot.position(self._edge[0])
        return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())

    def statistics(self) -> dict[str, Any]:
        """The keys of :meth:`CBFRRTstar.statistics` that apply, plus the steering status."""
        solved = self._reached
        return {
            "iterations": 1 if self._edge is not None else 0,
            "vertices": 2 if self._edge is not None else 0,
            "best_cost": self.best_cost,
            "first_solution_time": self._time if solved else None,
            "first_solution_vertices": 2 if solved else None,
            "first_solution_iteration": 0 if solved else None,
            "qp_solves": self.qp_solves,
            "steer_status": None if self._status is None else self._status.name,
            "steps": 0 if self._edge is None else len(self._edge[2]),
        }

    progress_properties = staticmethod(CBFRRTstar.progress_properties)
    progress_ompl = CBFRRTstar.progress_ompl

    def solution_trajectory(self) -> Edge | None:
        """``(states, inputs, durations)`` of the attempt (cut at the goal when it got there)."""
        return self._edge

    def solution_states(self) -> FloatArray | None:
        """Dense states of the attempt; None before :meth:`solve`."""
        return None if self._edge is None else self._edge[0]

    def tree_parents(self) -> NDArray[np.int64]:
        """The two-vertex "tree": start and end of the attempt."""
        return np.array([-1, 0], dtype=np.int64) if self._edge is not None else np.zeros(0, dtype=np.int64)

    def edge_trajectory(self, i: int) -> Edge | None:
        """The attempt for vertex 1; None for the root."""
        if self._edge is None or not 0 <= i < 2:
            raise IndexError(f"vertex {i} out of range")
        return self._edge if i == 1 else None
