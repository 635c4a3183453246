r"""CBF-RRT, CBF-RRT* and Adaptive CBF-RRT* as a pure-Python OMPL planner.

:class:`CBFRRTstar` implements Algorithm 1 of the paper on top of the
lockstep steering of :mod:`cbf_ompl.steering`:

1. **Sample** a state: with probability ``goal_bias`` a point of the goal
   disc, otherwise uniform in the bounds (yaw in :math:`[-\pi, \pi)`,
   velocity in the speed box); the adaptive variant draws from the space
   information's valid state sampler when that sampler adapts to goal
   trajectories (:class:`cbf_ompl.sampler.CrossEntropySampler`).
2. **Nearest** vertex by the reference point's Euclidean distance.
3. **Comp_uOL**: the target is the sample pulled to within ``range``
   (:math:`\eta`) of the nearest vertex in position; other components come
   from the sample.
4. **ExpLPlanning** (exploratory CBF-QP steering) gives a safe trajectory
   whose end is the new vertex; it is accepted unless it made no step.
5. **Near** set within :math:`r = \min(\lambda(\log|V|/|V|)^{1/(d+1)}, \eta)`.
6. **Choose parent** among the near vertices with one batched call of the
   exact CLF-CBF-QP steering (``ExtLPlanning``) to the new state.
7. **Rewire** every near vertex that the new vertex reaches more cheaply
   (one batched exact-steering call), propagating the cost change to the
   descendants. Exact steering ends *exactly* at the target state, so a
   rewired vertex keeps its state and its children's edges stay attached.
8. **extToGoal**: exploratory steering from the new vertex to the goal; a
   trajectory that ends in the goal disc becomes a goal leaf and is
   recorded in :math:`\mathcal{G}` (fed to an adaptive sampler).
9. **Path shortcutting** (optional, ``path_shortcut``; not in the paper):
   once the best path has improved, RRT*-Smart style shortcuts along it
   with exact steering (:mod:`cbf_ompl.shortcut`); the shortened path joins
   :math:`\mathcal{G}`.

The edge cost is the arc length of the reference point. Every tree state and
every straight segment between consecutive integration states is safe by
construction of the steering (no collision checking).

OMPL wheel constraints (see the project's OMPL notes): only ``solve``,
``setup`` and ``clear`` are overridden, states come from ``si.allocState()``,
the start from ``getPlannerInputStates().nextStart()``, and every exception
inside ``solve`` is caught and reported as ``CRASH``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from ompl import base as ob
from ompl import control as oc
from ompl import geometric as og
from ompl import util as ou

from .cbf_qp import ClassKGains
from .qp import available_backends
from .exceptions import ParameterError
from .robots import Robot
from .scene import Scene
from .shortcut import PathShortcutter
from .steering import ExactSteering, ExploratorySteering, SteeringResult

__all__ = [
    "CBFRRTstar",
    "GoalTrajectory",
    "ParamSpec",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

# Costs closer than this are treated as equal, so that rounding in the arc
# lengths never triggers a rewire that does not really improve anything.
_COST_EPS = 1e-12
# Interval between two progress samples [s]. Planner Arena's Progress page
# fits a loess curve (span 0.1) per planner, which is singular below about
# 40 samples: at OMPL's default of 0.05 s a planner solving late in a few
# short runs had 29 finite samples and the page showed an error.
_PROGRESS_PERIOD = 0.01
_INITIAL_CAPACITY = 256
# Near sets up to this size use the sequential plain-float exact steering.
_EXACT_SCALAR_ROWS = 512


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
# qpsolvers ones); daqp is the fast default and the only one the plain-float
# kernel uses directly.
_QP_BACKENDS = tuple(available_backends())


class CBFRRTstar(ob.Planner):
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
    **params
        Initial parameter values, see :attr:`PARAMS` and :meth:`settings`.

    Raises
    ------
    ParameterError
        For an unknown parameter or an invalid value.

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
    ``path_shortcut`` (default False, the paper's algorithm) adds step 9 of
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
        "time_step": ParamSpec(0.05, 0.0, 1.0, "0.01:0.01:0.2", open_low=True),
        "exact_max_steps": ParamSpec(100, 1, 100000, "20:10:1000", kind="int"),
        "exact_tolerance": ParamSpec(0.1, 0.0, math.inf, "0.001:0.005:0.5", open_low=True),
        "goal_bias": ParamSpec(0.05, 0.0, 1.0, "0.0:0.05:1.0"),
        "goal_extension_range": ParamSpec(4.0, 0.0, math.inf, "1.0:0.5:inf", open_low=True),
        "alpha1": ParamSpec(1.0, 0.0, math.inf, "0.1:0.1:20.0", open_low=True),
        "alpha2": ParamSpec(1.0, 0.0, math.inf, "0.1:0.1:20.0", open_low=True),
        "clf_rate": ParamSpec(2.0, 0.0, math.inf, "0.5:0.5:10.0", open_low=True),
        # Exact steering's u_ref: the paper's zero, or the open-loop plan (ExactSteering's ``reference``).
        "exact_reference": ParamSpec("zero", kind="str", suggested="zero,plan", choices=("zero", "plan")),
        "qp_backend": ParamSpec("daqp", kind="str", suggested=",".join(_QP_BACKENDS), choices=_QP_BACKENDS),
        # 0: no limit. A positive value ends solve() after that many iterations
        # (counted over the tree's life), which makes runs reproducible bit for
        # bit whatever the machine's speed (a time limit cannot).
        "max_iterations": ParamSpec(0, 0, 10**12, "0:100:100000", kind="int"),
        # RRT*-Smart style path optimisation (not in the paper; cbf_ompl.shortcut).
        "path_shortcut": ParamSpec(False, suggested="0,1", kind="bool"),
        "shortcut_max_steps": ParamSpec(400, 1, 100000, "100:50:2000", kind="int"),
        # Cross-entropy sampler (Adaptive CBF-RRT*, paper §VI); see cbf_ompl.sampler.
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
        # early elite trajectory; see cbf_ompl.sampler. Used in "persistent"
        # mode; "literal" mode always freezes, as Algorithm 2 reads.
        "sampler_freeze": ParamSpec(False, suggested="0,1", kind="bool"),
        "sampler_mode": ParamSpec(
            "persistent", kind="str", suggested="persistent,literal", choices=("persistent", "literal")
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
        **params: Any,
    ) -> None:
        if name is None:
            name = "CBFRRT" if not rewire else ("AdaptiveCBFRRTstar" if adaptive else "CBFRRTstar")
        super().__init__(si, name)
        # The protected si_ of ob.Planner is not reachable from Python.
        self.si_ = si
        self.scene = scene
        self.robot = robot
        self.adaptive = bool(adaptive)
        self.rewire = bool(rewire)
        self._is_control = isinstance(si, oc.SpaceInformation)
        self._values: dict[str, Any] = {k: spec.default for k, spec in self.PARAMS.items()}
        for key, value in params.items():
            self.set_param(key, value)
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
        # The relative-degree-1 discrete CBF condition needs alpha1 * dt <= 1.
        if key in ("alpha1", "time_step") and self.robot.relative_degree == 1:
            a1 = v if key == "alpha1" else self._values["alpha1"]
            dt = v if key == "time_step" else self._values["time_step"]
            if a1 * dt > 1.0:
                raise ParameterError(key, value, f"alpha1 * time_step must be <= 1 (alpha1={a1}, time_step={dt})")
        self._values[key] = v
        # Steering objects carry the parameters; rebuild them lazily.
        self._explore = None
        self._exact = None
        self._shortcutter = None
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
        """The adaptive variant's sampler: the user's if it adapts, else our own.

        A sampler installed with ``si.setValidStateSamplerAllocator`` that
        has ``add_goal_trajectory`` (e.g. :class:`~cbf_ompl.sampler.CrossEntropySampler`
        with custom settings) is used as is; otherwise a
        :class:`~cbf_ompl.sampler.CrossEntropySampler` is built from the
        ``sampler_*`` parameters. A fresh one per run (after :meth:`clear`),
        seeded from OMPL's RNG, so Benchmark runs are independent and
        reproducible.
        """
        if not self.adaptive or self._vss is not None:
            return
        try:
            vss = self.si_.allocValidStateSampler()
        except Exception:  # noqa: BLE001 - fall back to our own sampler
            vss = None
        if vss is None or not hasattr(vss, "add_goal_trajectory"):
            from .sampler import CrossEntropySampler

            v = self._values
            vss = CrossEntropySampler(
                self.si_,
                self.robot,
                rho=v["sampler_rho"],
                points_per_trajectory=v["sampler_points"],
                bandwidth=v["sampler_bandwidth"],
                n_v=v["sampler_n_v"],
                kl_threshold=v["sampler_kl_threshold"],
                density_probability=v["sampler_density_probability"],
                mode=v["sampler_mode"],
                freeze=bool(v["sampler_freeze"]) or v["sampler_mode"] == "literal",
                check_ompl_validity=False,
            )
        self._vss = vss

    def clear(self) -> None:
        """Drop the tree, statistics and reported solution; the next solve starts afresh."""
        super().clear()
        self._reset_tree()
        # A fresh generator is drawn from OMPL's RNG at the next solve, so a
        # seeded sequence of Benchmark runs stays reproducible.
        self._rng = None
        self._vss = None

    def _reset_tree(self) -> None:
        cap = _INITIAL_CAPACITY
        n = self.robot.state_dim
        self._n = 0
        self._X = np.empty((cap, n))
        self._parent = np.full(cap, -1, dtype=np.int64)
        self._cost = np.zeros(cap)
        self._edge_arc = np.zeros(cap)
        self._is_goal = np.zeros(cap, dtype=bool)
        self._children: list[list[int]] = []
        self._edges: list[tuple[FloatArray, FloatArray, FloatArray] | None] = []
        self.goal_trajectories: list[GoalTrajectory] = []
        self.iterations = 0
        self.rewires = 0
        self.qp_solves = 0
        self.first_solution_time: float | None = None
        self.first_solution_vertices: int | None = None
        self.first_solution_iteration: int | None = None
        self.progress: list[dict[str, float]] = []
        self._solve_time = 0.0  # accumulated over solve calls on the same tree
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
        v = self._values
        return dict(dt=v["time_step"], gains=ClassKGains(v["alpha1"], v["alpha2"]), backend=v["qp_backend"])

    def exact_steering(self, max_steps: int) -> ExactSteering:
        """The planner's exact steering (its parameters) with a step budget of ``max_steps``."""
        v = self._values
        return ExactSteering(
            self.robot,
            self.scene.barriers(),
            max_steps=max_steps,
            tolerance=v["exact_tolerance"],
            clf_rate=v["clf_rate"],
            reference=v["exact_reference"],
            # Near sets run row by row on the plain-float kernel, which is
            # faster than lockstep numpy at these sizes and lets each
            # reached row tighten the bound that prunes the rest.
            scalar_rows=_EXACT_SCALAR_ROWS,
            **self._steering_options(),
        )

    # ------------------------------------------------------------ statistics

    @property
    def vertices(self) -> int:
        """Number of tree vertices (goal leaves included)."""
        return self._n

    @property
    def best_cost(self) -> float:
        """Cost of the best goal vertex (``inf`` without one)."""
        g = self._goal_indices()
        return float(self._cost[g].min()) if len(g) else math.inf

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
        """Adaptations reported by the adaptive sampler (None without one)."""
        return self._sampler_attr(("adaptations", "num_adaptations", "n_adaptations"))

    @property
    def sampler_kl(self) -> float | None:
        """Last KL divergence reported by the adaptive sampler (None without one)."""
        return self._sampler_attr(("last_kl", "kl", "kl_divergence"))

    def _sampler_attr(self, names: tuple[str, ...]) -> Any:
        if self._vss is None:
            return None
        for nm in names:
            if hasattr(self._vss, nm):
                return getattr(self._vss, nm)
        return None

    def statistics(self) -> dict[str, Any]:
        """Run statistics: iterations, vertices, costs, first-solution data, QP solves, ..."""
        return {
            "iterations": self.iterations,
            "vertices": self._n,
            "best_cost": self.best_cost,
            "first_solution_time": self.first_solution_time,
            "first_solution_vertices": self.first_solution_vertices,
            "first_solution_iteration": self.first_solution_iteration,
            "qp_solves": self.qp_solves,
            "rewires": self.rewires,
            "shortcuts": self.shortcuts,
            "goal_trajectories": len(self.goal_trajectories),
            "sampler_adaptations": self.sampler_adaptations,
            "sampler_kl": self.sampler_kl,
            "sampler_converged": self._sampler_attr(("converged",)),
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

    # ------------------------------------------------------------ tree access

    def tree_states(self) -> FloatArray:
        """``(V, n)`` copy of the vertex states."""
        return self._X[: self._n].copy()

    def tree_parents(self) -> NDArray[np.int64]:
        """``(V,)`` parent indices (-1 for the root)."""
        return self._parent[: self._n].copy()

    def tree_costs(self) -> FloatArray:
        """``(V,)`` cost-to-come of each vertex [m]."""
        return self._cost[: self._n].copy()

    def tree_goal_mask(self) -> NDArray[np.bool_]:
        """``(V,)`` which vertices are goal leaves."""
        return self._is_goal[: self._n].copy()

    def edge_arc_lengths(self) -> FloatArray:
        """``(V,)`` arc length of each vertex's edge from its parent (0 for the root)."""
        return self._edge_arc[: self._n].copy()

    def edge_trajectory(self, i: int) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """``(states, inputs, durations)`` of vertex ``i``'s edge from its parent; None for the root."""
        if not 0 <= i < self._n:
            raise IndexError(f"vertex {i} out of range [0, {self._n})")
        return self._edges[i]

    def planner_data(self) -> ob.PlannerData:
        """An ``ob.PlannerData`` of the tree built from Python (vertices and parent edges).

        The start vertex is added with ``addStartVertex`` and goal leaves
        with ``addGoalVertex``; vertex ``i`` of the tree is vertex ``i`` of
        the data.
        """
        pd = ob.PlannerData(self.si_)
        # PlannerDataVertex keeps a raw pointer and PlannerData indexes
        # vertices by that pointer: a state freed by Python before the next
        # allocation is reused, and the vertex is silently merged. So every
        # state stays alive until decoupleFromPlanner() has deep-copied them.
        keep = []
        for i in range(self._n):
            st = self.si_.allocState()
            keep.append(st)
            self.robot.state_to_ompl(self._X[i], st)
            vtx = ob.PlannerDataVertex(st, 0)
            if i == 0:
                pd.addStartVertex(vtx)
            elif self._is_goal[i]:
                pd.addGoalVertex(vtx)
            else:
                pd.addVertex(vtx)
        for i in range(1, self._n):
            pd.addEdge(int(self._parent[i]), i)
        pd.decoupleFromPlanner()
        del keep
        return pd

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
        robot, scene = self.robot, self.scene
        st = self.getPlannerInputStates().nextStart()
        if st is not None and self._n == 0:
            q0 = robot.state_from_ompl(st)
            if not bool(scene.is_free(robot.position(q0[None, :]))[0]):
                log.error("%s: invalid start: position %s is not free", self.getName(), q0[:2].tolist())
                return ob.PlannerStatus(ob.PlannerStatus.INVALID_START)
            self._add_vertex(q0, -1, 0.0, None, False)
        if self._n == 0:
            log.error("%s: no start state", self.getName())
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_START)
        if not bool(scene.is_free(np.asarray(scene.goal, dtype=float)[None, :])[0]):
            log.error("%s: invalid goal: the goal centre %s is not free", self.getName(), list(scene.goal))
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_GOAL)
        if self._rng is None:
            # Seeded from OMPL's RNG so ou.RNG.setSeed makes runs reproducible.
            self._rng = np.random.default_rng(ou.RNG().uniformInt(0, 2**31 - 2))
        self._ensure_sampler()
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
            self._iterate(ptc, base + now - t0)
            if self._shortcutter is not None and not ptc():
                self._shortcut_best_path(ptc)
            self.iterations += 1
            # Improvements are also recorded when they happen, so time-to-cost
            # figures are not rounded up to the next progress period.
            best = self.best_cost
            improved = best < recorded_cost - _COST_EPS
            if improved:
                recorded_cost = best
                self._record_progress(base + time.perf_counter() - t0)
                # Rewiring and shortcuts lower costs without a new goal leaf;
                # the problem definition gets the better path at once.
                self._report()
            if self.iteration_hook is not None:
                self.iteration_hook(self)
            if improved and self._cost_threshold_met():
                log.info("%s: cost threshold met at cost %.4f", self.getName(), best)
                break
        self._solve_time = base + time.perf_counter() - t0
        self._record_progress(self._solve_time)
        return self._report()

    def _record_progress(self, t: float) -> None:
        self.progress.append(
            {"time": t, "vertices": float(self._n), "best_cost": self.best_cost, "iterations": float(self.iterations)}
        )

    # ------------------------------------------------------------ one iteration

    def _iterate(self, ptc: Any, elapsed: float) -> None:
        assert self._explore is not None and self._exact is not None
        robot = self.robot
        n = self._n
        eta = self._values["range"]
        q_s = self._sample()
        # Nearest by reference point; goal leaves are never extended.
        P = self._X[:n, :2]
        d2 = np.einsum("ij,ij->i", P - q_s[:2], P - q_s[:2])
        d2[self._is_goal[:n]] = np.inf
        i_near = int(np.argmin(d2))
        q_near = self._X[i_near]
        dist = math.sqrt(d2[i_near])
        target = q_s.copy()
        if dist > 0.0:
            target[:2] = q_near[:2] + (min(eta, dist) / dist) * (q_s[:2] - q_near[:2])
        res = self._explore.steer(q_near[None, :], target[None, :], ptc)
        self.qp_solves += int(res.qp_solves.sum())
        if res.num_states[0] <= 1:
            return
        q_new = res.end_states[0].copy()
        parent, cost_new = i_near, self._cost[i_near] + float(res.arc_length[0])
        edge = _edge(res, 0)
        arc_new = float(res.arc_length[0])

        near = np.empty(0, dtype=np.int64)
        if self.rewire and not ptc():
            nv = max(n, 2)
            r = min(self._values["rewire_factor"] * (math.log(nv) / nv) ** (1.0 / (robot.state_dim + 1)), eta)
            dn = np.einsum("ij,ij->i", P - q_new[:2], P - q_new[:2])
            dn[self._is_goal[:n]] = np.inf
            near = np.flatnonzero(dn <= r * r)
            # An edge is never shorter than the straight line, so a near vertex
            # whose cost plus that distance already loses cannot win: skipping
            # it saves its exact steering without changing the result.
            lower = self._cost[near] + np.sqrt(dn[near])
            keep = (lower < cost_new - _COST_EPS) & (near != i_near)
            # Most promising first: with a shared bound each reached row
            # tightens the bound the later rows are pruned against.
            order = np.argsort(lower[keep], kind="stable")
            cand_rows = near[keep][order]
            if len(cand_rows):
                ex = self._exact.steer(
                    self._X[cand_rows],
                    np.repeat(q_new[None, :], len(cand_rows), axis=0),
                    ptc,
                    cost_offsets=self._cost[cand_rows],
                    cost_bounds=np.full(len(cand_rows), cost_new - _COST_EPS),
                    shared_bound=True,
                )
                self.qp_solves += int(ex.qp_solves.sum())
                cand = np.where(ex.reached, self._cost[cand_rows] + ex.arc_length, np.inf)
                k = int(np.argmin(cand))
                if cand[k] < cost_new - _COST_EPS:
                    parent, cost_new, arc_new = int(cand_rows[k]), float(cand[k]), float(ex.arc_length[k])
                    edge = _edge(ex, k)
        i_new = self._add_vertex(q_new, parent, cost_new, edge, False, arc_new)

        if self.rewire and len(near) and not ptc():
            dist_new = np.sqrt(np.einsum("ij,ij->i", self._X[near, :2] - q_new[:2], self._X[near, :2] - q_new[:2]))
            # Same lower bound as above: only vertices that could get cheaper.
            others = near[(near != parent) & (cost_new + dist_new < self._cost[near] - _COST_EPS)]
            if len(others):
                ex = self._exact.steer(
                    np.repeat(q_new[None, :], len(others), axis=0),
                    self._X[others],
                    ptc,
                    cost_offsets=np.full(len(others), cost_new),
                    cost_bounds=self._cost[others] - _COST_EPS,
                )
                self.qp_solves += int(ex.qp_solves.sum())
                for k in np.flatnonzero(ex.reached):
                    j = int(others[k])
                    c = cost_new + float(ex.arc_length[k])
                    if c < self._cost[j] - _COST_EPS:
                        self._reparent(j, i_new, c, _edge(ex, int(k)), float(ex.arc_length[k]))
                        self.rewires += 1

        if not ptc():
            self._extend_to_goal(i_new, elapsed, ptc)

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
        if not obj.isSatisfied(ob.Cost(self.best_cost)):
            return False
        geometric = path.asGeometric() if self._is_control else path
        return bool(obj.isSatisfied(geometric.cost(obj)))

    def _shortcut_best_path(self, ptc: Any) -> None:
        """Shortcut the best path once it has improved since the last walk (``path_shortcut``)."""
        assert self._shortcutter is not None
        g = self._goal_indices()
        if not len(g):
            return
        best = int(g[np.argmin(self._cost[g])])
        if self._cost[best] >= self._shortcut_cost - _COST_EPS:
            return
        n = self._n
        found = self._shortcutter.shortcuts(np.asarray(self._chain(best)), self._X[:n], self._cost[:n], ptc)
        # Walk order: each later vertex is an ancestor of the earlier ones.
        for sc in found:
            self._reparent(sc.vertex, sc.parent, sc.cost, sc.edge, sc.arc)
        self.shortcuts += len(found)
        self._shortcut_cost = float(self._cost[best])
        if found:
            self._record_goal_trajectory(best)

    def _sample(self) -> FloatArray:
        rng = self._rng
        assert rng is not None
        robot, scene = self.robot, self.scene
        n = robot.state_dim
        if rng.random() < self._values["goal_bias"]:
            q = self._uniform_state(rng)
            rad = scene.goal_radius * math.sqrt(rng.random())
            ang = rng.uniform(-math.pi, math.pi)
            q[0] = scene.goal[0] + rad * math.cos(ang)
            q[1] = scene.goal[1] + rad * math.sin(ang)
            return q
        vss = self._vss
        if self.adaptive and vss is not None and hasattr(vss, "add_goal_trajectory"):
            if hasattr(vss, "sample_array"):
                # numpy fast path: no OMPL state in the inner loop.
                q = np.asarray(vss.sample_array(1), dtype=float).reshape(-1)
            else:
                st = self.si_.allocState()
                q = robot.state_from_ompl(st) if vss.sample(st) else np.full(n, np.nan)
            if q.shape == (n,) and np.all(np.isfinite(q)):
                return q
        return self._uniform_state(rng)

    def _uniform_state(self, rng: np.random.Generator) -> FloatArray:
        robot, scene = self.robot, self.scene
        n = robot.state_dim
        q = np.zeros(n)
        (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
        q[0] = rng.uniform(x_lo, x_hi)
        q[1] = rng.uniform(y_lo, y_hi)
        vmax = float(getattr(robot, "v_max", 1.0))
        for i in range(2, n):
            if i in robot.angle_indices:
                q[i] = rng.uniform(-math.pi, math.pi)
            else:
                # Non-angular extra components are velocities (double integrator).
                q[i] = rng.uniform(-vmax, vmax)
        return q

    def _extend_to_goal(self, i_new: int, elapsed: float, ptc: Any = None) -> None:
        assert self._explore is not None
        scene, robot = self.scene, self.robot
        q = self._X[i_new]
        goal = np.asarray(scene.goal, dtype=float)
        delta = goal - q[:2]
        if float(np.hypot(*delta)) > self._values["goal_extension_range"]:
            return
        target = np.zeros(robot.state_dim)
        target[:2] = goal
        for a in robot.angle_indices:
            # Arrive heading along the straight line to the goal.
            target[a] = math.atan2(delta[1], delta[0])
        res = self._explore.steer(q[None, :], target[None, :], ptc)
        self.qp_solves += int(res.qp_solves.sum())
        if res.num_states[0] <= 1:
            return
        end = res.end_states[0]
        if not bool(scene.goal_contains(robot.position(end[None, :]))[0]):
            return
        arc = float(res.arc_length[0])
        g = self._add_vertex(end.copy(), i_new, self._cost[i_new] + arc, _edge(res, 0), True, arc)
        if self.first_solution_time is None:
            self.first_solution_time = elapsed
            self.first_solution_vertices = self._n
            self.first_solution_iteration = self.iterations
        self._record_goal_trajectory(g)

    def _record_goal_trajectory(self, g: int) -> None:
        """Add goal vertex ``g``'s current path to :math:`\\mathcal{G}` (and the adaptive sampler); report it."""
        states = self._dense_states(g)
        gt = GoalTrajectory(states, float(self._cost[g]), g)
        self.goal_trajectories.append(gt)
        vss = self._vss
        if self.adaptive and vss is not None and hasattr(vss, "add_goal_trajectory"):
            vss.add_goal_trajectory(states, gt.cost)
        # Report improvements at once, so exactSolnPlannerTerminationCondition
        # and cost thresholds can stop the run as soon as a path exists.
        self._report()

    # ------------------------------------------------------------ tree edits

    def _add_vertex(
        self,
        q: FloatArray,
        parent: int,
        cost: float,
        edge: tuple[FloatArray, FloatArray, FloatArray] | None,
        is_goal: bool,
        arc: float = 0.0,
    ) -> int:
        i = self._n
        if i == len(self._X):
            cap = 2 * len(self._X)
            self._X = np.resize(self._X, (cap, self._X.shape[1]))
            for nm in ("_parent", "_cost", "_edge_arc", "_is_goal"):
                old = getattr(self, nm)
                new = np.zeros(cap, dtype=old.dtype)
                new[:i] = old[:i]
                setattr(self, nm, new)
        self._X[i] = q
        self._parent[i] = parent
        self._cost[i] = cost
        self._edge_arc[i] = arc
        self._is_goal[i] = is_goal
        self._children.append([])
        self._edges.append(edge)
        if parent >= 0:
            self._children[parent].append(i)
        self._n = i + 1
        return i

    def _reparent(
        self, j: int, new_parent: int, cost: float, edge: tuple[FloatArray, FloatArray, FloatArray], arc: float
    ) -> None:
        old = int(self._parent[j])
        self._children[old].remove(j)
        self._children[new_parent].append(j)
        self._parent[j] = new_parent
        self._edges[j] = edge
        self._edge_arc[j] = arc
        delta = cost - self._cost[j]
        # Every descendant's cost-to-come changes by the same amount.
        stack = [j]
        while stack:
            v = stack.pop()
            self._cost[v] += delta
            stack.extend(self._children[v])

    def _chain(self, i: int) -> list[int]:
        out = []
        while i >= 0:
            out.append(i)
            i = int(self._parent[i])
        out.reverse()
        return out

    def _dense_states(self, i: int) -> FloatArray:
        chain = self._chain(i)
        parts = [self._X[chain[0]][None, :]]
        for v in chain[1:]:
            e = self._edges[v]
            assert e is not None
            parts.append(e[0][1:])
        return np.vstack(parts)

    def _goal_indices(self) -> NDArray[np.int64]:
        return np.flatnonzero(self._is_goal[: self._n])

    # ------------------------------------------------------------ solutions

    def _report(self) -> ob.PlannerStatus:
        pdef = self.getProblemDefinition()
        g = self._goal_indices()
        if len(g):
            best = int(g[np.argmin(self._cost[g])])
            approx, diff, key = False, 0.0, float(self._cost[best])
        else:
            d = np.hypot(*(self._X[: self._n, :2] - np.asarray(self.scene.goal)).T) - self.scene.goal_radius
            best = int(np.argmin(d))
            approx, diff = True, max(0.0, float(d[best]))
            key = diff
        rep = self._reported
        better = (
            rep is None
            or not pdef.hasSolution()
            or (rep[0] and not approx)
            or (rep[0] == approx and key < rep[1] - _COST_EPS)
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
        chain = self._chain(i)

        def ompl_state(q: FloatArray) -> Any:
            s = si.allocState()
            robot.state_to_ompl(q, s)
            return s

        if self._is_control:
            path = oc.PathControl(si)
            path.append(ompl_state(self._X[chain[0]]))
            for v in chain[1:]:
                e = self._edges[v]
                assert e is not None
                states, inputs, durations = e
                for k in range(len(durations)):
                    c = si.allocControl()
                    robot.control_to_ompl(inputs[k], c)
                    path.append(ompl_state(states[k + 1]), c, float(durations[k]))
            return path
        path = og.PathGeometric(si)
        for q in self._dense_states(i):
            path.append(ompl_state(q))
        return path

    def solution_trajectory(self) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """Dense ``(states, inputs, durations)`` of the best solution (as :meth:`solution_states`)."""
        if self._n == 0:
            return None
        g = self._goal_indices()
        if len(g):
            end = int(g[np.argmin(self._cost[g])])
        else:
            d = np.hypot(*(self._X[: self._n, :2] - np.asarray(self.scene.goal)).T)
            end = int(np.argmin(d))
        chain = self._chain(end)
        m = self.robot.control_dim
        inputs = [np.zeros((0, m))]
        durations = [np.zeros(0)]
        for v in chain[1:]:
            e = self._edges[v]
            assert e is not None
            inputs.append(e[1])
            durations.append(e[2])
        return self._dense_states(end), np.vstack(inputs), np.concatenate(durations)

    def solution_states(self) -> FloatArray | None:
        """Dense states of the best solution (exact if any, else approximate); None without a tree."""
        if self._n == 0:
            return None
        g = self._goal_indices()
        if len(g):
            return self._dense_states(int(g[np.argmin(self._cost[g])]))
        d = np.hypot(*(self._X[: self._n, :2] - np.asarray(self.scene.goal)).T)
        return self._dense_states(int(np.argmin(d)))


def _edge(res: SteeringResult, i: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    n = int(res.num_states[i])
    return (res.states[i, :n].copy(), res.inputs[i, : n - 1].copy(), res.durations[i, : n - 1].copy())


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
