r"""CBF-RRT, CBF-RRT* and Adaptive CBF-RRT* as an OMPL planner.

:class:`CBFRRTstar` implements Algorithm 1 of the paper: the planner owns
the parameters, the lifecycle and the solve loop (termination, progress,
:math:`\mathcal{G}`, the adaptive sampler, optional path shortcutting); the
steps of one iteration are in :mod:`cbf_ompl.planning.growth`, the tree (vertex
storage and neighbour queries, native) in :mod:`cbf_ompl.planning.tree`, and the
OMPL output (tree access, planner data, solution paths) in
:mod:`cbf_ompl.planning.tree_planner`. Its *defaults* differ from the paper in the
places :data:`cbf_ompl.planning.presets.PAPER_DEVIATIONS` lists (goal bias,
extToGoal for every variant within 4 m, the sampler's density share and
stop, ``c3``, the slack weight, the CLF, ...); ``preset="paper"`` sets
every one of them to the paper's value.

Steps 1-8 are listed in :mod:`cbf_ompl.planning.growth`. Step 9, **path
shortcutting** (``path_shortcut``, on by default; not in the paper): once
the best path has improved, RRT*-Smart style shortcuts along it with exact
steering (:mod:`cbf_ompl.planning.shortcut`; in the core's slices,
``native/src/plan/shortcut.hpp``, on the native loop); the shortened path
joins :math:`\mathcal{G}`.

OMPL wheel constraints (see the project's OMPL notes): only ``solve``,
``setup`` and ``clear`` are overridden, states come from ``si.allocState()``,
the start from ``getPlannerInputStates().nextStart()``, and every exception
inside ``solve`` is caught and reported as ``CRASH``.

OMPL's contract (issue 21; ``docs/ompl-contract.md``): the planner plans to
the problem definition's goal (:func:`~cbf_ompl.ompl_edge.problem_goal.goal_disc`),
reports a path as exact only when the goal's own ``isSatisfied`` holds at its
last state and every state passes the setup's ``si.isValid``
(:mod:`cbf_ompl.planning.tree_planner`), installs path length when the
problem has no objective, and accepts ``solve(seconds)``
(:mod:`cbf_ompl.planning.contract`).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from ompl import base as ob
from ompl import control as oc
from ompl import util as ou

from . import growth

from .adaptive_sampling import AdaptiveSampler, ArraySampler, make_adaptive_sampler, sampler_attr
from . import contract
from ..exceptions import CbfOmplError
from .goal_disc import GoalDisc
from ..ompl_edge.problem_goal import goal_disc
from .parameters import PARAMS, STEERING_PARAMS, ParamSpec, install_accessors, parameter_defaults, steering_settings
from .presets import paper_clf_robot, preset_values
from ..robots import Robot
from ..geometry.scene import Scene
from .goal_record import GoalRecording, GoalTrajectory
from .state_io import planner_handles_time
from .report_pacing import REPORT_PERIOD, report_period
from .shortcut import PathShortcutter
from ..ompl_edge.space_checks import check_space_information
from .native_cross_entropy import native_cross_entropy
from .native_loop import NativeLoop, native_loop
from ..native import _core
from ..steering import ExactSteering, ExploratorySteering
from .tree import SearchTree

__all__ = [
    "CBFRRTstar",
    "GoalTrajectory",
    "ParamSpec",
    "STEERING_PARAMS",
    "steering_settings",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

# Costs closer than this are treated as equal (see cbf_ompl.planning.growth).
_COST_EPS = growth.COST_EPS
# Interval between two progress samples [s]. Planner Arena's Progress page
# fits a loess curve (span 0.1) per planner, which is singular with too few
# samples; OMPL's default of 0.05 s gave too few for a planner solving late
# in short runs (the counts: DEVELOPERS.md, the Planner Arena loess row).
_PROGRESS_PERIOD = 0.01
# Iterations per slice when neither max_iterations nor a hook bounds it (the
# deadline ends slices long before).
_SLICE = 10**9


class CBFRRTstar(GoalRecording):
    r"""CBF-RRT* (and CBF-RRT, Adaptive CBF-RRT*) for OMPL setups.

    Works in an ``og.SimpleSetup`` (solutions are dense ``og.PathGeometric``)
    and in an ``oc.SimpleSetup`` (solutions are ``oc.PathControl`` with the
    steering's inputs and step durations).

    Parameters
    ----------
    si
        The setup's space information (``ob.SpaceInformation`` or
        ``oc.SpaceInformation``), whose state space is the robot's.
    scene
        The scene; its barriers drive the steering. It must be the scene of
        the setup's validity checker where that is a
        :class:`~cbf_ompl.ompl_edge.validity.SceneValidityChecker`. Start and
        goal come from the problem definition, not from the scene.
    robot
        The robot model.
    adaptive
        Use the adaptive sampler if the space information provides one
        (a bool, or 0/1; strings are refused).
    rewire
        False gives CBF-RRT (no near set, no choose-parent, no rewiring).
    name
        Planner name; default ``"CBFRRT"``, ``"CBFRRTstar"`` or
        ``"AdaptiveCBFRRTstar"``.
    preset
        ``"paper"``: start from the paper's values instead of the defaults
        (:data:`cbf_ompl.planning.presets.PAPER_DEVIATIONS` lists every difference);
        None (default): the defaults.
    **params
        Initial parameter values of their own types (no strings for numbers
        and booleans: the string form is :meth:`set_param`'s and
        :meth:`params`'s, as in OMPL), see :attr:`PARAMS` and :meth:`settings`.

    Raises
    ------
    ParameterError
        For an argument of the wrong type (field ``si``, ``scene``,
        ``robot``, ``adaptive``, ``rewire``, ``name``), an unknown parameter
        or an invalid value, a space information whose state or control
        space does not fit the robot and the scene
        (:func:`cbf_ompl.ompl_edge.space_checks.check_space_information`), a
        space whose distance is not the reference point's
        (:func:`cbf_ompl.planning.contract.check_metric`), or a scene that is
        not the setup's (:func:`cbf_ompl.planning.contract.check_setup_scene`).
    SceneError
        For a moving scene when the native core was built without time
        (:func:`~cbf_ompl.planning.state_io.planner_handles_time`; the
        obstacle's ``velocity`` / ``path`` is named).

    Notes
    -----
    Why each default is what it is: :mod:`cbf_ompl.planning.parameters`.
    """

    #: Parameter table: name -> spec (suggested ranges as in OMPL's ``params()``);
    #: see :data:`cbf_ompl.planning.parameters.PARAMS`.
    PARAMS: ClassVar[dict[str, ParamSpec]] = PARAMS

    def __init__(
        self,
        si: Any,
        scene: Scene,
        robot: Robot,
        *,
        adaptive: bool = False,
        rewire: bool = True,
        name: str | None = None,
        preset: str | None = None,
        **params: Any,
    ) -> None:
        # Before OMPL's binding sees them: its TypeError would name no argument.
        contract.check_planner_arguments(si, scene, robot, name)
        adaptive = contract.check_bool("adaptive", adaptive)
        rewire = contract.check_bool("rewire", rewire)
        if name is None:
            name = "CBFRRT" if not rewire else ("AdaptiveCBFRRTstar" if adaptive else "CBFRRTstar")
        # A core built without time would plan a moving scene as if it stood still.
        if scene.is_moving and not planner_handles_time():
            scene.require_static("CBF-RRT* (this build of the native core does not steer in time)")
        contract.check_setup_scene(si, scene)
        # A space that does not fit the robot would fail deep inside solve.
        check_space_information(si, scene, robot)
        contract.check_metric(si)
        super().__init__(si, name)
        # The protected si_ of ob.Planner is not reachable from Python.
        self.si_ = si
        self.scene = scene
        self.robot = robot
        self.adaptive = adaptive
        self.rewire = rewire
        self._is_control = isinstance(si, oc.SpaceInformation)
        self._values: dict[str, Any] = parameter_defaults(self.PARAMS, robot)
        #: The preset the parameters started from (None: the defaults).
        self.preset = preset
        # A preset first (cbf_ompl.planning.presets), so explicit parameters override it.
        for key, value in {**preset_values(preset), **params}.items():
            self._set(key, value, strings=False)
        #: False runs the Python reference loop even where the core could (tests, profiles).
        self.use_native_loop = True
        #: Optional ``hook(planner)`` called after every iteration (tests, plots).
        self.iteration_hook: Callable[[CBFRRTstar], None] | None = None
        self._explore: ExploratorySteering | None = None
        self._exact: ExactSteering | None = None
        self._shortcutter: PathShortcutter | None = None
        self._vss: Any = None
        self._rng: np.random.Generator | None = None
        #: The goal the iterations aim at (the problem definition's, read at solve); None before.
        self.goal: GoalDisc | None = None
        #: Why the last solve refused the problem (a typed error), or None.
        self.last_error: CbfOmplError | None = None
        # Keeps the default objective alive (the problem definition holds it from C++).
        self._default_objective: Any = None
        self._reset_tree()

    # Properties and OMPL-style setX/getX accessors, generated below the class.

    # ------------------------------------------------------------ lifecycle

    def setup(self) -> None:
        """Prepare steering, the sampler and the generator, install path length if the problem has no objective; idempotent."""
        super().setup()
        self._ensure_objective()
        self._ensure_steering()
        self._ensure_sampler()
        self._ensure_rng()

    def _ensure_rng(self) -> None:
        """The planner's generator, seeded from OMPL's RNG so ``ou.RNG.setSeed`` makes runs reproducible.

        Drawn when the planner is set up (and, after :meth:`clear`, at the
        next solve), in the thread that sets it up: planners set up in one
        thread and solved in several get the seeds of the set-up order, not
        of the order in which the threads happen to reach their first slice.
        """
        if self._rng is None:
            self._rng = np.random.default_rng(ou.RNG().uniformInt(0, 2**31 - 2))

    def _ensure_sampler(self) -> None:
        """The adaptive variant's sampler (:func:`~cbf_ompl.planning.adaptive_sampling.make_adaptive_sampler`).

        A fresh one per run (after :meth:`clear`), seeded from OMPL's RNG, so
        Benchmark runs are independent and reproducible.
        """
        if not self.adaptive or self._vss is not None:
            return
        self._vss = make_adaptive_sampler(self.si_, self.robot, self._values)

    def clear(self) -> None:
        """Drop the tree, statistics and reported solution; the next solve starts afresh."""
        super().clear()
        self._reset_tree()
        # A fresh generator is drawn from OMPL's RNG at the next solve, so a
        # seeded sequence of Benchmark runs stays reproducible.
        self._rng = None
        self._vss = None

    def _reset_tree(self) -> None:
        # The reference point is the leading workspace_dim state components
        # (checked with the arguments, contract.check_dimensions).
        self._tree = SearchTree(self.robot.state_dim, self.robot.control_dim, self.robot.workspace_dim)
        self._loop: NativeLoop | growth.ReferenceLoop | None = None
        self.goal_trajectories: list[GoalTrajectory] = []
        self.iterations = 0
        self.rewires = 0
        #: Samples drawn from the informed set (``informed_fraction``).
        self.informed_samples = 0
        self.qp_solves = 0
        #: Extensions dropped by min_extension (a steering held at a wall; native core only).
        self.short_extensions = 0
        #: Exploratory steerings ended early as held at a wall (explore_hold_steps; native core only).
        self.held_steerings = 0
        self.first_solution_time: float | None = None
        self.first_solution_vertices: int | None = None
        self.first_solution_iteration: int | None = None
        #: Vertices and iterations when the adaptive density froze (the KL stop); None before.
        self.density_converged_vertices: int | None = None
        self.density_converged_iteration: int | None = None
        self.progress: list[dict[str, float]] = []
        self._solve_time = 0.0  # accumulated over solve calls on the same tree
        self._report_pending = False
        self._last_report = -math.inf
        self._report_wait = REPORT_PERIOD
        self._reported: tuple[bool, float] | None = None
        self._reported_path: Any = None
        self._reported_vertex = -1
        self._reported_cost = math.inf
        # Goal vertices whose path failed the setup's checks: vertex -> its cost then.
        self._rejected: dict[int, float] = {}
        #: Shortcuts applied (path_shortcut); counted apart from :attr:`rewires`.
        self.shortcuts = 0
        # Best cost when the last shortcut walk ended; a walk runs again only
        # once the best path has improved since (failed pairs are cached).
        self._shortcut_cost = math.inf
        if getattr(self, "_shortcutter", None) is not None:
            self._shortcutter.clear()

    def _ensure_steering(self) -> None:
        shortcut = bool(self._values["path_shortcut"])
        if self._explore is not None and self._exact is not None and (self._shortcutter is not None or not shortcut):
            return
        v = self._values
        self._explore = ExploratorySteering(
            self.robot,
            self.scene.barriers(),
            hold_steps=v["explore_hold_steps"],
            hold_progress=v["explore_hold_progress"],
            **self._steering_options(),
        )
        self._exact = self.exact_steering(v["exact_max_steps"])
        # A shortcut can span the whole path, hence its own step budget.
        self._shortcutter = (
            PathShortcutter(self.exact_steering(v["shortcut_max_steps"]), _COST_EPS, "tried") if shortcut else None
        )

    def _steering_options(self) -> dict[str, Any]:
        """Keyword arguments of both steering classes: the planner's :func:`steering_settings`."""
        return {"settings": steering_settings(self._values, self.robot)}

    def exact_steering(self, max_steps: int) -> ExactSteering:
        """The planner's exact steering (its parameters) with a step budget of ``max_steps``."""
        v = self._values
        exact_robot = paper_clf_robot(self.robot) if v["clf"] == "paper" else self.robot
        return ExactSteering(
            exact_robot,
            self.scene.barriers(),
            max_steps=max_steps,
            tolerance=v["exact_tolerance"],
            connect_on_stall=bool(v["exact_connect_on_stall"]),
            reference=v["exact_reference"],
            # Control setups replay paths through the CBF-QP propagator (control_path.py).
            filtered_connection=self._is_control,
            **self._steering_options(),
        )

    # ------------------------------------------------------------ solve

    def solve(self, ptc: Any) -> ob.PlannerStatus:
        """Grow the tree until ``ptc`` fires; report the best path to the problem definition.

        Parameters
        ----------
        ptc
            An ``ob.PlannerTerminationCondition``, or a time in seconds, as
            og.RRTstar's ``solve(double)`` overload takes
            (:func:`~cbf_ompl.planning.contract.termination_condition`: any
            time works; ``t <= 0`` and NaN plan nothing).

        Returns
        -------
        ob.PlannerStatus
            ``EXACT_SOLUTION`` only when the reported path's last state
            satisfies the problem definition's goal and every state passes
            ``si.isValid``; ``UNRECOGNIZED_GOAL_TYPE`` for a goal that is not
            a disc in position, ``ABORT`` for a scene or space that does not
            fit the setup (both with the typed error in :attr:`last_error`
            and the log); ``TIMEOUT`` when nothing was grown; ``CRASH`` for
            an unexpected exception (logged; none escapes, as an escaping
            exception aborts OMPL's Benchmark).

        Raises
        ------
        ParameterError
            Only from the ``double`` overload, which OMPL never calls: for a
            non-number, or ``inf`` with ``max_iterations`` 0.
        """
        if not isinstance(ptc, ob.PlannerTerminationCondition):
            ptc = contract.termination_condition(ptc, int(self._values["max_iterations"]))
        try:
            return self._solve(ptc)
        except Exception:  # noqa: BLE001 - an escaping exception aborts OMPL's Benchmark
            log.exception("%s: solve failed", self.getName())
            return ob.PlannerStatus(ob.PlannerStatus.CRASH)

    def _solve(self, ptc: Any) -> ob.PlannerStatus:
        # SimpleSetup calls setup() first; a bare solve() may not have.
        self._ensure_objective()
        self._ensure_steering()
        self.last_error = None
        try:
            invalid = self._check_problem()
        except CbfOmplError as e:
            # A problem the planner cannot plan: typed, logged, never raised into OMPL.
            self.last_error = e
            return contract.refusal_status(self.getName(), e)
        if invalid is not None:
            return invalid
        loop = self._ensure_loop()
        t0 = time.perf_counter()
        base = self._solve_time
        last_progress = -math.inf
        recorded_cost = self.progress[-1]["best_cost"] if self.progress else math.inf
        max_it = int(self._values["max_iterations"])
        while not ptc() and (max_it == 0 or self.iterations < max_it):
            now = time.perf_counter()
            if now - last_progress >= _PROGRESS_PERIOD:
                last_progress = now
                self._record_progress(base + now - t0)
                recorded_cost = self.best_cost
            # A hook sees every iteration; otherwise slices end at the next progress sample.
            budget = 1 if self.iteration_hook is not None else (max_it - self.iterations if max_it else _SLICE)
            part = loop.run(budget, _PROGRESS_PERIOD, ptc)
            self._absorb(part, base + time.perf_counter() - t0)
            if self.density_converged_vertices is None and sampler_attr(self._vss, ("converged",)):
                self.density_converged_vertices = self.vertices
                self.density_converged_iteration = self.iterations
            # The core shortcuts inside its slices (plan/shortcut.hpp); the reference loop here.
            if self._shortcutter is not None and not self.native_loop and not ptc():
                self._shortcut_best_path(ptc)
            # Improvements are also recorded when they happen (slices end at
            # them), so time-to-cost figures are not rounded up to the next
            # progress period.
            best = self.best_cost
            improved = best < recorded_cost - _COST_EPS
            if improved:
                recorded_cost = best
                self._record_progress(base + time.perf_counter() - t0)
            self._report_if_due(improved, best, ptc)
            if self.iteration_hook is not None:
                self.iteration_hook(self)
            if improved and self._cost_threshold_met():
                log.info("%s: cost threshold met at cost %.4f", self.getName(), best)
                break
        self._solve_time = base + time.perf_counter() - t0
        self._record_progress(self._solve_time)
        if len(self._tree) <= 1 and self._reported is None:
            # Nothing grown (a condition true at once): og.RRTstar reports no path and TIMEOUT.
            return ob.PlannerStatus(ob.PlannerStatus.TIMEOUT)
        return self._report(ptc)

    def _report_if_due(self, improved: bool, best: float, ptc: Any = None) -> None:
        """Hand an improvement to the problem definition, at most every :func:`report_period` after the first.

        A dense path of a thousand states takes milliseconds to convert to
        OMPL states, and later in a run the best cost improves dozens of
        times a second (rewiring, new goal leaves), so later improvements
        wait :func:`~cbf_ompl.planning.report_pacing.report_period` of the
        last report's cost (reports take a bounded share of the run). The
        first exact solution, one that meets the objective's cost threshold,
        and the final one at the end of :meth:`solve` are reported at once.
        ``best`` is :attr:`best_cost` now; the threshold is asked only when
        it improved (a pending cost that did not meet it before still does
        not).
        """
        self._report_pending |= improved
        if not self._report_pending:
            return
        now = time.perf_counter()
        first = self._reported is None or self._reported[0]
        if first or now - self._last_report >= self._report_wait or (improved and self._meets_threshold(best)):
            self._report(ptc)
            self._report_pending = False
            self._last_report = now
            self._report_wait = report_period(time.perf_counter() - now)

    # ------------------------------------------------------------ iterations

    @property
    def native_loop(self) -> bool:
        """Whether the native core runs the iterations (else :class:`~cbf_ompl.planning.growth.ReferenceLoop`).

        The core runs them when both steering objects run in the core
        (built-in robot and barriers, an embedded QP backend) and
        :attr:`use_native_loop` is True; False before the first :meth:`solve`.
        """
        return isinstance(self._loop, NativeLoop)

    def _growth_config(self) -> growth.GrowthConfig:
        v = self._values
        if self.goal is None:
            self._use_goal(goal_disc(self.getProblemDefinition().getGoal(), self.si_, self.robot))
        assert self.goal is not None
        return growth.GrowthConfig(
            range=v["range"],
            rewire_factor=v["rewire_factor"],
            goal_bias=v["goal_bias"],
            goal_extension_range=v["goal_extension_range"],
            min_extension=v["min_extension"],
            goal_any_vertex=bool(v["goal_any_vertex"]),
            rewire=self.rewire,
            ext_to_goal=self.adaptive or v["ext_to_goal"] == "all",
            goal=self.goal,
            velocity_sample_fraction=v["velocity_sample_fraction"],
            informed_fraction=v["informed_fraction"],
            goal_edge_cut=bool(v["goal_edge_cut"]),
            cost=v["cost"],
            retime_max_subtree=v["retime_max_subtree"],
        )

    def _ensure_loop(self) -> NativeLoop | growth.ReferenceLoop:
        """The loop over the current tree, steering and sampler (built once per tree and parameter set)."""
        self._ensure_steering()
        self._ensure_sampler()
        self._ensure_rng()
        if self._loop is not None:
            return self._loop
        assert self._explore is not None and self._exact is not None
        vss = self._vss if self.adaptive and isinstance(self._vss, AdaptiveSampler) else None
        config = self._growth_config()
        loop: NativeLoop | growth.ReferenceLoop | None = None
        if self.use_native_loop and (vss is None or isinstance(vss, ArraySampler)):
            seed = int(self._rng.integers(0, 2**63 - 1))
            steps = int(self._values["shortcut_max_steps"]) if self._values["path_shortcut"] else None
            # The planner's own cross-entropy sampler runs in the core where it can.
            core_vss = native_cross_entropy(vss, self.si_) if vss is not None else None
            loop = native_loop(
                self._tree, self._explore, self._exact, self.robot, self.scene, config, seed, core_vss or vss, steps,
                float(self._values["shortcut_share"]),
            )
            if loop is not None and core_vss is not None:
                self._vss = core_vss
        if loop is None:
            loop = growth.ReferenceLoop(
                self._tree, self._explore, self._exact, self.robot, self.scene, config, self._rng, vss, self.si_
            )
        self._loop = loop
        return loop

    def _shortcut_best_path(self, ptc: Any) -> None:
        """Shortcut the best path once it has improved since the last walk (``path_shortcut``)."""
        assert self._shortcutter is not None
        tree = self._tree
        best = tree.best_goal()
        if best < 0 or tree.cost(best) >= self._shortcut_cost - _COST_EPS:
            return
        qp_before = self._shortcutter.qp_solves
        found = self._shortcutter.shortcuts(tree.chain(best), tree.states, tree.costs, ptc)
        self.qp_solves += self._shortcutter.qp_solves - qp_before
        # Walk order: each later vertex is an ancestor of the earlier ones.
        for sc in found:
            tree.reparent(sc.vertex, sc.parent, sc.cost, sc.edge, sc.arc)
        self.shortcuts += len(found)
        self._shortcut_cost = tree.cost(best)
        if found:
            self._record_goal_trajectory(best)


install_accessors(CBFRRTstar)
