r"""CBF-RRT, CBF-RRT* and Adaptive CBF-RRT* as an OMPL planner.

:class:`CBFRRTstar` implements Algorithm 1 of the paper: the planner owns
the parameters, the lifecycle and the solve loop (termination, progress,
:math:`\mathcal{G}`, the adaptive sampler, optional path shortcutting); the
steps of one iteration are in :mod:`cbf_ompl.growth`, the tree (vertex
storage and neighbour queries, native) in :mod:`cbf_ompl.tree`, and the
OMPL output (tree access, planner data, solution paths) in
:mod:`cbf_ompl.tree_planner`. Its *defaults* differ from the paper in the
places :data:`cbf_ompl.presets.PAPER_DEVIATIONS` lists (goal bias,
extToGoal for every variant within 4 m, the sampler's density share and
stop, ``c3``, the slack weight, the CLF, ...); ``preset="paper"`` sets
every one of them to the paper's value.

Steps 1-8 are listed in :mod:`cbf_ompl.growth`. Step 9, **path
shortcutting** (optional, ``path_shortcut``; not in the paper): once
the best path has improved, RRT*-Smart style shortcuts along it with exact
steering (:mod:`cbf_ompl.shortcut`); the shortened path joins
:math:`\mathcal{G}`.

OMPL wheel constraints (see the project's OMPL notes): only ``solve``,
``setup`` and ``clear`` are overridden, states come from ``si.allocState()``,
the start from ``getPlannerInputStates().nextStart()``, and every exception
inside ``solve`` is caught and reported as ``CRASH``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from ompl import base as ob
from ompl import control as oc
from ompl import util as ou

from . import growth

from .adaptive_sampling import cem_statistics, make_adaptive_sampler, sampler_attr
from .qp import available_backends
from .exceptions import ParameterError
from .presets import paper_clf_robot, preset_values
from .robots import Robot
from .geometry.scene import Scene
from .shortcut import PathShortcutter
from .space_checks import check_space_information
from .native.planner_loop import NativeLoop, native_loop
from .steering import DEFAULT_STEERING, ClassKGains, ExactSteering, ExploratorySteering, SteeringSettings
from .tree import SearchTree
from .tree_planner import TreePlannerBase

__all__ = [
    "CBFRRTstar",
    "GoalTrajectory",
    "ParamSpec",
    "steering_settings",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

# Costs closer than this are treated as equal (see cbf_ompl.growth).
_COST_EPS = growth.COST_EPS
# Interval between two progress samples [s]. Planner Arena's Progress page
# fits a loess curve (span 0.1) per planner, which is singular below about
# 40 samples: at OMPL's default of 0.05 s a planner solving late in a few
# short runs had 29 finite samples and the page showed an error.
_PROGRESS_PERIOD = 0.01
# Iterations per slice when neither max_iterations nor a hook bounds it (the
# deadline ends slices long before).
_SLICE = 10**9
# Least interval between two reports of an improved path to the problem
# definition [s] (the first one is immediate, see _report_if_due).
_REPORT_PERIOD = 0.1


@dataclass(frozen=True)
class ParamSpec:
    """Suggested range and default of one planner parameter.

    Attributes
    ----------
    default
        Default value.
    low, high
        Admissible range (inclusive unless ``open_low``); values outside raise
        :class:`~cbf_ompl.exceptions.ParameterError`.
    suggested
        Human-readable suggested range, OMPL style (``"0.1:0.1:5.0"``).
    kind
        ``"float"``, ``"int"``, ``"bool"`` (given as a bool or 0/1) or ``"str"``.
    open_low
        Whether ``low`` itself is excluded.
    choices
        Admissible values of a ``"str"`` parameter.
    """

    default: float | int | str
    low: float = -math.inf
    high: float = math.inf
    suggested: str = ""
    kind: str = "float"
    open_low: bool = False
    choices: tuple[str, ...] = ()


@dataclass(frozen=True)
class GoalTrajectory:
    """A goal-reaching trajectory of :math:`\\mathcal{G}`, root to goal leaf.

    Attributes
    ----------
    states
        ``(L, n)`` dense integration states at the time it was found.
    cost
        Its cost (reference-point arc length) at that time [m].
    vertex
        Index of the goal vertex.
    """

    states: FloatArray
    cost: float
    vertex: int


# Every backend registered at import time (daqp, proxqp and the installed
# qpsolvers ones); daqp is the fast default and the one the native core
# serves with its own solver (the others run the numpy reference steering).
_QP_BACKENDS = tuple(available_backends())

#: Planner parameter -> the :class:`~cbf_ompl.steering.SteeringSettings` field it sets
#: (``alpha1``/``alpha2``: the fields of its ``gains``). Their defaults and
#: range checks are the settings' own; set_param validates through them.
STEERING_PARAMS = {
    "time_step": "dt",
    "alpha1": "alpha1",
    "alpha2": "alpha2",
    "clf_rate": "clf_rate",
    "slack_weight": "slack_weight",
    "qp_backend": "backend",
}


def steering_settings(values: Mapping[str, Any], robot: Robot) -> SteeringSettings:
    """The steering settings of planner parameter ``values``, checked for ``robot``.

    Parameters missing from ``values`` (a planner whose table has no
    ``alpha2``, say) keep the defaults of
    :data:`~cbf_ompl.steering.DEFAULT_STEERING`.

    Raises
    ------
    ParameterError
        On the settings' field (``dt``, not ``time_step``) for a value out
        of range or not suited to the robot.
    """
    d = DEFAULT_STEERING
    gains = ClassKGains(values.get("alpha1", d.gains.alpha1), values.get("alpha2", d.gains.alpha2))
    return SteeringSettings(
        dt=values.get("time_step", d.dt),
        gains=gains,
        backend=values.get("qp_backend", d.backend),
        clf_rate=values.get("clf_rate", d.clf_rate),
        slack_weight=values.get("slack_weight", d.slack_weight),
    ).check_for(robot)


class CBFRRTstar(TreePlannerBase):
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
        The scene; its barriers drive the steering and its goal disc is the
        goal (the problem definition's goal is not consulted).
    robot
        The robot model.
    adaptive
        Use the adaptive sampler if the space information provides one.
    rewire
        False gives CBF-RRT (no near set, no choose-parent, no rewiring).
    name
        Planner name; default ``"CBFRRT"``, ``"CBFRRTstar"`` or
        ``"AdaptiveCBFRRTstar"``.
    preset
        ``"paper"``: start from the paper's values instead of the defaults
        (:data:`cbf_ompl.presets.PAPER_DEVIATIONS` lists every difference);
        None (default): the defaults.
    **params
        Initial parameter values, see :attr:`PARAMS` and :meth:`settings`.

    Raises
    ------
    ParameterError
        For an unknown parameter or an invalid value, or a space information
        whose state or control space does not fit the robot and the scene
        (:func:`cbf_ompl.space_checks.check_space_information`).

    Notes
    -----
    Defaults: ``range`` 1.5 m (the paper's :math:`\eta`); ``rewire_factor``
    6.0 (:math:`\lambda`; the radius then stays at :math:`\eta` for the first
    ~350 vertices with :math:`d = 2` and ~10^4 with :math:`d = 4`, the vertex
    counts a Python planner reaches in seconds, so rewiring stays effective;
    costs are pruned by the straight-line lower bound before any exact
    steering, which keeps the large near set cheap); ``clf_rate`` 2.0 (in free-space tests with
    1.5 m targets, :math:`c_3 = 1` needed ~150 steps and missed targets at
    80, :math:`c_3 = 4` reached fastest but with up to 25% longer arcs, while
    2.0 reached every target in ~70-80 steps with arcs within 15% of the
    straight line); ``exact_max_steps`` 100 (with :math:`c_3 = 2` exact
    steering over at most :math:`\eta` needed at most ~85 steps in those
    tests, and the budget bounds the time a failing row costs: steering runs
    at roughly 0.4-1.3 ms per lockstep step, so one iteration's exact-steering
    call stays around 0.1 s at worst) and ``exact_tolerance`` 0.1 (the
    terminal connection closes the gap exactly; in 1500-iteration runs on
    the ``paper`` scene 0.1 grew the tree ~10% faster per CPU second than
    0.05 with the same or slightly lower path costs, because the min-norm
    CLF control slows down exponentially near the target).
    ``path_shortcut`` (default False; not in the paper) adds step 9 of
    the module docstring; ``shortcut_max_steps`` (400) is its exact-steering
    budget, enough for about 17 m at the unicycle's 1 m/s with ``time_step``
    0.05 plus the CLF's exponential approach.
    ``goal_extension_range`` bounds extToGoal to vertices within that
    distance of the goal centre (the paper tries from every new vertex; that
    is ``inf`` here), because a long exploratory horizon costs ~0.2 ms per
    step and would dominate every iteration.
    """

    #: Parameter table: name -> spec (suggested ranges as in OMPL's ``params()``).
    PARAMS: ClassVar[dict[str, ParamSpec]] = {
        "range": ParamSpec(1.5, 0.0, math.inf, "0.1:0.1:5.0", open_low=True),
        "rewire_factor": ParamSpec(6.0, 0.0, math.inf, "1.0:0.5:20.0", open_low=True),
        # Steering parameters: defaults and range checks are SteeringSettings' (STEERING_PARAMS).
        "time_step": ParamSpec(DEFAULT_STEERING.dt, suggested="0.01:0.01:0.2"),
        "exact_max_steps": ParamSpec(100, 1, 100000, "20:10:1000", kind="int"),
        "exact_tolerance": ParamSpec(0.1, 0.0, math.inf, "0.001:0.005:0.5", open_low=True),
        "goal_bias": ParamSpec(0.05, 0.0, 1.0, "0.0:0.05:1.0"),
        "goal_extension_range": ParamSpec(4.0, 0.0, math.inf, "1.0:0.5:inf", open_low=True),
        "alpha1": ParamSpec(DEFAULT_STEERING.gains.alpha1, suggested="0.1:0.1:20.0"),
        "alpha2": ParamSpec(DEFAULT_STEERING.gains.alpha2, suggested="0.1:0.1:20.0"),
        "clf_rate": ParamSpec(DEFAULT_STEERING.clf_rate, suggested="0.5:0.5:10.0"),
        # w_delta of the CLF-CBF-QP cost ||u - u_ref||^2 + w_delta delta^2 (the paper: 1).
        "slack_weight": ParamSpec(DEFAULT_STEERING.slack_weight, suggested="1:10:1e4"),
        # Exact steering's CLF: the robot's own, or the paper's (Example 1; unicycle only).
        "clf": ParamSpec("robot", kind="str", suggested="robot,paper", choices=("robot", "paper")),
        # A STALLED exact attempt that the terminal connection can close is kept (the paper disregards it).
        "exact_connect_on_stall": ParamSpec(True, suggested="0,1", kind="bool"),
        # extToGoal for every variant ("all") or only with adapFlag (Algorithm 1: "adaptive").
        "ext_to_goal": ParamSpec("all", kind="str", suggested="all,adaptive", choices=("all", "adaptive")),
        # Whether any vertex whose position lies in the goal disc is a solution (not only goal leaves).
        "goal_any_vertex": ParamSpec(False, suggested="0,1", kind="bool"),
        # Exact steering's u_ref: the paper's zero, or the open-loop plan (ExactSteering's ``reference``).
        "exact_reference": ParamSpec("zero", kind="str", suggested="zero,plan", choices=("zero", "plan")),
        "qp_backend": ParamSpec(
            DEFAULT_STEERING.backend, kind="str", suggested=",".join(_QP_BACKENDS), choices=_QP_BACKENDS
        ),
        # 0: no limit. A positive value ends solve() after that many iterations
        # (counted over the tree's life), which makes runs reproducible bit for
        # bit whatever the machine's speed (a time limit cannot); across
        # machines, up to rounding (DEVELOPERS.md).
        "max_iterations": ParamSpec(0, 0, 10**12, "0:100:100000", kind="int"),
        # RRT*-Smart style path optimisation (not in the paper; cbf_ompl.shortcut).
        "path_shortcut": ParamSpec(False, suggested="0,1", kind="bool"),
        "shortcut_max_steps": ParamSpec(400, 1, 100000, "100:50:2000", kind="int"),
        # Cross-entropy sampler (Adaptive CBF-RRT*, paper §VI); see cbf_ompl.planning.cross_entropy.
        "sampler_rho": ParamSpec(0.1, 0.0, 1.0, "0.01:0.01:1.0", open_low=True),
        "sampler_points": ParamSpec(20, 1, 10000, "5:5:100", kind="int"),
        "sampler_bandwidth": ParamSpec(0.5, 0.0, math.inf, "0.05:0.05:3.0", open_low=True),
        "sampler_n_v": ParamSpec(5, 1, 100000, "1:1:50", kind="int"),
        "sampler_kl_threshold": ParamSpec(0.1, 0.0, math.inf, "0.01:0.01:1.0", open_low=True),
        # 0.3, not Algorithm 2's 0.5 (documented deviation): with the density
        # following the elite set for the whole run (sampler_freeze False), a
        # 0.5 share locked 3 of 10 paper-scene runs into a worse homotopy class;
        # 0.3 kept the uniform share large enough to find the best class.
        "sampler_density_probability": ParamSpec(0.3, 0.0, 1.0, "0.0:0.1:1.0"),
        # The paper's optDensityFlag (KL test freezes the density). Off by
        # default (documented deviation): it fired at |G| = 10-15 on a single
        # early elite trajectory; see cbf_ompl.planning.cross_entropy. Used in "persistent"
        # mode; "literal" mode always freezes, as Algorithm 2 reads.
        "sampler_freeze": ParamSpec(False, suggested="0,1", kind="bool"),
        "sampler_mode": ParamSpec(
            "persistent", kind="str", suggested="persistent,literal,paper", choices=("persistent", "literal", "paper")
        ),
        "sampler_kl_method": ParamSpec(
            "monte-carlo", kind="str", suggested="monte-carlo,grid", choices=("monte-carlo", "grid")
        ),
    }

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
        if name is None:
            name = "CBFRRT" if not rewire else ("AdaptiveCBFRRTstar" if adaptive else "CBFRRTstar")
        super().__init__(si, name)
        # A space that does not fit the robot would fail deep inside solve.
        check_space_information(si, scene, robot)
        # The protected si_ of ob.Planner is not reachable from Python.
        self.si_ = si
        self.scene = scene
        self.robot = robot
        self.adaptive = bool(adaptive)
        self.rewire = bool(rewire)
        self._is_control = isinstance(si, oc.SpaceInformation)
        self._values: dict[str, Any] = {k: spec.default for k, spec in self.PARAMS.items()}
        #: The preset the parameters started from (None: the defaults).
        self.preset = preset
        # A preset first (cbf_ompl.presets), so explicit parameters override it.
        for key, value in {**preset_values(preset), **params}.items():
            self.set_param(key, value)
        #: False runs the Python reference loop even where the core could (tests, profiles).
        self.use_native_loop = True
        #: Optional ``hook(planner)`` called after every iteration (tests, plots).
        self.iteration_hook: Callable[[CBFRRTstar], None] | None = None
        self._explore: ExploratorySteering | None = None
        self._exact: ExactSteering | None = None
        self._shortcutter: PathShortcutter | None = None
        self._vss: Any = None
        self._rng: np.random.Generator | None = None
        self._reset_tree()

    # ------------------------------------------------------------ parameters

    def set_param(self, key: str, value: Any) -> None:
        """Set parameter ``key`` after validating it.

        Raises
        ------
        ParameterError
            For an unknown parameter or a value outside its range.
        """
        spec = self.PARAMS.get(key)
        if spec is None:
            raise ParameterError(key, value, f"unknown parameter; known: {', '.join(sorted(self.PARAMS))}")
        if spec.kind == "str":
            if value not in spec.choices:
                raise ParameterError(key, value, f"must be one of {list(spec.choices)}")
            v: Any = str(value)
        elif spec.kind == "bool":
            # OMPL's boolean parameters are 0/1; floats and strings are refused.
            if not isinstance(value, (bool, int, np.bool_, np.integer)) or value not in (0, 1):
                raise ParameterError(key, value, "must be a bool (or 0/1)")
            v = bool(value)
        else:
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise ParameterError(key, value, "must be a number")
            if spec.kind == "int":
                if float(value) != int(value):
                    raise ParameterError(key, value, "must be an integer")
                v = int(value)
            else:
                v = float(value)
            if math.isnan(v) or v < spec.low or v > spec.high or (spec.open_low and v == spec.low):
                lo = "(" if spec.open_low else "["
                raise ParameterError(key, value, f"must be in {lo}{spec.low}, {spec.high}]")
        if key in STEERING_PARAMS:
            # The settings' own checks, the cross-field alpha1 * dt <= 1 among them.
            try:
                steering_settings({**self._values, key: v}, self.robot)
            except ParameterError as e:
                same = e.field == STEERING_PARAMS[key]
                raise ParameterError(key, value, e.reason if same else str(e)) from None
        self._values[key] = v
        if key == "max_iterations":
            return  # read by the solve loop only
        # Steering objects and the loop carry the parameters; rebuild them lazily.
        self._explore = None
        self._exact = None
        self._shortcutter = None
        self._loop = None
        if key.startswith("sampler_"):
            self._vss = None

    def get_param(self, key: str) -> Any:
        """Current value of parameter ``key``."""
        if key not in self._values:
            raise ParameterError(key, None, f"unknown parameter; known: {', '.join(sorted(self.PARAMS))}")
        return self._values[key]

    def settings(self) -> dict[str, Any]:
        """All parameter values plus the variant flags, for logs and Benchmark ``common``."""
        out: dict[str, Any] = dict(self._values)
        out["adaptive"] = self.adaptive
        out["rewire"] = self.rewire
        return out

    @classmethod
    def suggested_ranges(cls) -> dict[str, str]:
        """Suggested range of every parameter (OMPL ``"low:step:high"`` style)."""
        return {k: spec.suggested for k, spec in cls.PARAMS.items()}

    # Properties and OMPL-style setX/getX accessors, generated below the class.

    # ------------------------------------------------------------ lifecycle

    def setup(self) -> None:
        """Prepare steering and the sampler; idempotent."""
        super().setup()
        self._ensure_steering()
        self._ensure_sampler()

    def _ensure_sampler(self) -> None:
        """The adaptive variant's sampler (:func:`~cbf_ompl.adaptive_sampling.make_adaptive_sampler`).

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
        # The reference point (position) is the first two state components.
        self._tree = SearchTree(self.robot.state_dim, self.robot.control_dim, workspace_dim=2)
        self._loop: NativeLoop | growth.ReferenceLoop | None = None
        self.goal_trajectories: list[GoalTrajectory] = []
        self.iterations = 0
        self.rewires = 0
        self.qp_solves = 0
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
        self._reported: tuple[bool, float] | None = None
        self._reported_path: Any = None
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
        self._explore = ExploratorySteering(self.robot, self.scene.barriers(), **self._steering_options())
        self._exact = self.exact_steering(v["exact_max_steps"])
        # A shortcut can span the whole path, hence its own step budget.
        self._shortcutter = (
            PathShortcutter(self.exact_steering(v["shortcut_max_steps"]), _COST_EPS) if shortcut else None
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
            **self._steering_options(),
        )

    # ------------------------------------------------------------ statistics

    @property
    def vertices(self) -> int:
        """Number of tree vertices (goal leaves included)."""
        return len(self._tree)

    @property
    def best_cost(self) -> float:
        """Cost of the best goal vertex (``inf`` without one)."""
        return self._tree.best_cost()

    @property
    def sampler(self) -> Any:
        """The adaptive variant's valid state sampler (None before setup or when not adaptive)."""
        return self._vss

    @property
    def num_goal_trajectories(self) -> int:
        """:math:`|\\mathcal{G}|`."""
        return len(self.goal_trajectories)

    @property
    def sampler_adaptations(self) -> int | None:
        """Adaptations (CEM iterations) reported by the adaptive sampler (None without one)."""
        return cem_statistics(self._vss)["sampler_adaptations"]

    @property
    def sampler_kl(self) -> float | None:
        """Last KL divergence reported by the adaptive sampler (None without one)."""
        return cem_statistics(self._vss)["sampler_kl"]

    @property
    def sampler_kl_history(self) -> list[float | None] | None:
        """The divergence at each CEM iteration, oldest first; None without a sampler.

        See :func:`~cbf_ompl.adaptive_sampling.cem_statistics`.
        """
        return cem_statistics(self._vss)["sampler_kl_history"]

    def statistics(self) -> dict[str, Any]:
        """Run statistics: iterations, vertices, costs, first-solution data, QP solves, ...

        For the adaptive variant also the CEM record: ``sampler_adaptations``
        (CEM iterations), ``sampler_kl`` (the last divergence),
        ``sampler_kl_history`` (one per iteration), ``sampler_converged``
        and ``density_converged_vertices`` / ``_iteration`` (when the KL
        stop froze the density).
        """
        return {
            "iterations": self.iterations,
            "vertices": self.vertices,
            "best_cost": self.best_cost,
            "first_solution_time": self.first_solution_time,
            "first_solution_vertices": self.first_solution_vertices,
            "first_solution_iteration": self.first_solution_iteration,
            "qp_solves": self.qp_solves,
            "rewires": self.rewires,
            "shortcuts": self.shortcuts,
            "goal_trajectories": len(self.goal_trajectories),
            **cem_statistics(self._vss),
            "density_converged_vertices": self.density_converged_vertices,
            "density_converged_iteration": self.density_converged_iteration,
            "preset": self.preset,
        }

    @staticmethod
    def progress_properties() -> list[str]:
        """OMPL-style progress property names (sorted; Benchmark adds ``"time REAL"``)."""
        return ["best cost REAL", "iterations INTEGER", "vertices INTEGER"]

    def progress_ompl(self) -> list[dict[str, str]]:
        """:attr:`progress` as OMPL Benchmark ``runsProgressData`` rows (strings, with ``time REAL``)."""
        return [
            {
                "time REAL": f"{p['time']:.6f}",
                "best cost REAL": repr(p["best_cost"]) if math.isfinite(p["best_cost"]) else "inf",
                "iterations INTEGER": str(int(p["iterations"])),
                "vertices INTEGER": str(int(p["vertices"])),
            }
            for p in self.progress
        ]

    # ------------------------------------------------------------ solve

    def solve(self, ptc: Any) -> ob.PlannerStatus:
        """Grow the tree until ``ptc`` fires; report the best path to the problem definition."""
        try:
            return self._solve(ptc)
        except Exception:  # noqa: BLE001 - an escaping exception aborts OMPL's Benchmark
            log.exception("%s: solve failed", self.getName())
            return ob.PlannerStatus(ob.PlannerStatus.CRASH)

    def _solve(self, ptc: Any) -> ob.PlannerStatus:
        # SimpleSetup calls setup() first; a bare solve() may not have.
        self._ensure_steering()
        invalid = self._check_problem()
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
            if self._shortcutter is not None and not ptc():
                self._shortcut_best_path(ptc)
            # Improvements are also recorded when they happen (slices end at
            # them), so time-to-cost figures are not rounded up to the next
            # progress period.
            best = self.best_cost
            improved = best < recorded_cost - _COST_EPS
            if improved:
                recorded_cost = best
                self._record_progress(base + time.perf_counter() - t0)
            self._report_if_due(improved)
            if self.iteration_hook is not None:
                self.iteration_hook(self)
            if improved and self._cost_threshold_met():
                log.info("%s: cost threshold met at cost %.4f", self.getName(), best)
                break
        self._solve_time = base + time.perf_counter() - t0
        self._record_progress(self._solve_time)
        return self._report()

    def _report_if_due(self, improved: bool) -> None:
        """Hand an improvement to the problem definition, at most every ``_REPORT_PERIOD`` after the first.

        A dense path of a few hundred states takes milliseconds to convert to
        OMPL states, and later in a run the best cost improves dozens of
        times a second (rewiring, new goal leaves), so later improvements
        wait up to ``_REPORT_PERIOD``. The first exact solution, one that
        meets the objective's cost threshold, and the final one at the end
        of :meth:`solve` are reported at once.
        """
        self._report_pending |= improved
        if not self._report_pending:
            return
        now = time.perf_counter()
        first = self._reported is None or self._reported[0]
        if first or now - self._last_report >= _REPORT_PERIOD or self._meets_threshold(self.best_cost):
            self._report()
            self._report_pending = False
            self._last_report = now

    def _meets_threshold(self, cost: float) -> bool:
        pdef = self.getProblemDefinition()
        return bool(pdef.hasOptimizationObjective() and pdef.getOptimizationObjective().isSatisfied(ob.Cost(cost)))

    def _check_problem(self) -> ob.PlannerStatus | None:
        """Add the root from the start state; INVALID_START / INVALID_GOAL, or None when both are fine."""
        robot, scene = self.robot, self.scene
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
        if not bool(scene.is_free(np.asarray(scene.goal, dtype=float)[None, :])[0]):
            log.error("%s: invalid goal: the goal centre %s is not free", self.getName(), list(scene.goal))
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_GOAL)
        return None

    def _record_progress(self, t: float) -> None:
        self.progress.append(
            {
                "time": t,
                "vertices": float(len(self._tree)),
                "best_cost": self.best_cost,
                "iterations": float(self.iterations),
            }
        )

    # ------------------------------------------------------------ iterations

    @property
    def native_loop(self) -> bool:
        """Whether the native core runs the iterations (else :class:`~cbf_ompl.growth.ReferenceLoop`).

        The core runs them when both steering objects run in the core
        (built-in robot and barriers, an embedded QP backend) and
        :attr:`use_native_loop` is True; False before the first :meth:`solve`.
        """
        return isinstance(self._loop, NativeLoop)

    def _growth_config(self) -> growth.GrowthConfig:
        v = self._values
        return growth.GrowthConfig(
            range=v["range"],
            rewire_factor=v["rewire_factor"],
            goal_bias=v["goal_bias"],
            goal_extension_range=v["goal_extension_range"],
            goal_any_vertex=bool(v["goal_any_vertex"]),
            rewire=self.rewire,
            ext_to_goal=self.adaptive or v["ext_to_goal"] == "all",
        )

    def _ensure_loop(self) -> NativeLoop | growth.ReferenceLoop:
        """The loop over the current tree, steering and sampler (built once per tree and parameter set)."""
        self._ensure_steering()
        self._ensure_sampler()
        if self._rng is None:
            # Seeded from OMPL's RNG so ou.RNG.setSeed makes runs reproducible.
            self._rng = np.random.default_rng(ou.RNG().uniformInt(0, 2**31 - 2))
        if self._loop is not None:
            return self._loop
        assert self._explore is not None and self._exact is not None
        vss = self._vss if self.adaptive and hasattr(self._vss, "add_goal_trajectory") else None
        config = self._growth_config()
        loop: NativeLoop | growth.ReferenceLoop | None = None
        if self.use_native_loop and (vss is None or hasattr(vss, "sample_array")):
            seed = int(self._rng.integers(0, 2**63 - 1))
            loop = native_loop(self._tree, self._explore, self._exact, self.robot, self.scene, config, seed, vss)
        if loop is None:
            loop = growth.ReferenceLoop(
                self._tree, self._explore, self._exact, self.robot, self.scene, config, self._rng, vss, self.si_
            )
        self._loop = loop
        return loop

    def _absorb(self, part: growth.Slice, elapsed: float) -> None:
        """Counters and solutions of one slice of iterations."""
        first = self.iterations
        self.iterations += part.iterations
        self.qp_solves += part.qp_solves
        self.rewires += part.rewires
        goal_mask = self._tree.goal_mask
        for vertex, offset, size in part.solutions:
            self._note_solution(elapsed, first + offset, size)
            if vertex < len(goal_mask) and goal_mask[vertex]:
                self._record_goal_trajectory(vertex)

    def _note_solution(self, elapsed: float, iteration: int, vertices: int) -> None:
        """Record the first-solution time, vertices and iteration (once)."""
        if self.first_solution_time is None:
            self.first_solution_time = elapsed
            self.first_solution_vertices = vertices
            self.first_solution_iteration = iteration

    def _shortcut_best_path(self, ptc: Any) -> None:
        """Shortcut the best path once it has improved since the last walk (``path_shortcut``)."""
        assert self._shortcutter is not None
        tree = self._tree
        best = tree.best_goal()
        if best < 0 or tree.cost(best) >= self._shortcut_cost - _COST_EPS:
            return
        found = self._shortcutter.shortcuts(tree.chain(best), tree.states, tree.costs, ptc)
        # Walk order: each later vertex is an ancestor of the earlier ones.
        for sc in found:
            tree.reparent(sc.vertex, sc.parent, sc.cost, sc.edge, sc.arc)
        self.shortcuts += len(found)
        self._shortcut_cost = tree.cost(best)
        if found:
            self._record_goal_trajectory(best)

    def _record_goal_trajectory(self, g: int) -> None:
        """Add goal vertex ``g``'s current path to :math:`\\mathcal{G}` (and the adaptive sampler); report it."""
        states = self._tree.dense_states(g)
        gt = GoalTrajectory(states, self._tree.cost(g), g)
        self.goal_trajectories.append(gt)
        vss = self._vss
        if self.adaptive and vss is not None and hasattr(vss, "add_goal_trajectory"):
            vss.add_goal_trajectory(states, gt.cost)
            if self._loop is not None:
                self._loop.sampler_changed()

def _camel(name: str) -> str:
    return "".join(part.capitalize() for part in name.split("_"))


def _install_accessors() -> None:
    # One property plus setX/getX per parameter, so both Python and OMPL
    # naming conventions work (OMPL's params() is not bound in the wheel).
    for key in CBFRRTstar.PARAMS:

        def getter(self: CBFRRTstar, _k: str = key) -> Any:
            return self.get_param(_k)

        def setter(self: CBFRRTstar, value: Any, _k: str = key) -> None:
            self.set_param(_k, value)

        getter.__doc__ = f"Parameter ``{key}`` (see :attr:`CBFRRTstar.PARAMS`)."
        setattr(CBFRRTstar, key, property(getter, setter, doc=getter.__doc__))
        setattr(CBFRRTstar, "get" + _camel(key), getter)
        setattr(CBFRRTstar, "set" + _camel(key), setter)


_install_accessors()
