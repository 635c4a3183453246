r"""The parameters of :class:`~cbf_ompl.planning.planner.CBFRRTstar`: their table, checks and accessors.

Every parameter has one :class:`ParamSpec` in :data:`PARAMS` (default,
admissible range, OMPL-style suggested range). The steering parameters
(:data:`STEERING_PARAMS`) take their defaults and range checks from
:class:`~cbf_ompl.steering.SteeringSettings`, so each has one default and
one check. :func:`install_accessors` gives the planner one property and an
OMPL-style ``setX``/``getX`` pair per parameter (OMPL's ``params()`` is not
bound in the wheel).

**The defaults.** Defaults: ``range`` 1.5 m (the paper's :math:`\eta`); ``rewire_factor``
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
``path_shortcut`` (default True; not in the paper, so False in the
``paper`` preset) adds step 9 of
the module docstring; ``shortcut_max_steps`` (400) is its exact-steering
budget, enough for about 17 m at the unicycle's 1 m/s with ``time_step``
0.05 plus the CLF's exponential approach.
``cost`` (``"length"``, the paper's) is what a vertex's cost measures:
the reference point's arc length, or with ``"arrival_time"`` the time the
path arrives there (the tree's time rule: the sequential sum of the
durations from the start at t = 0). With arrival time the straight-line
bounds become distance / v, v the robot's bound on its reference point's
speed, and the informed set's diameter v c + goal radius, so both stay
admissible; the shortcut walk (``path_shortcut``) compares lengths and is
off then; the numpy reference loop has no arrival-time costs (a
:class:`~cbf_ompl.exceptions.ParameterError` on ``cost`` when a planner
needs it). ``retime_max_subtree`` (1000) caps the subtree a rewire may
re-time in a scene with moving obstacles (the rewire rule,
``native/src/plan/retime.hpp``; static scenes never re-time-check, so it
changes nothing there and has no paper value to deviate from).
0.05 plus the CLF's exponential approach. ``shortcut_share`` (0.05) budgets
the walks in the core: their steering work (steps times the barriers
checked) stays below that share of the steering work of the tree's own
iterations plus a head start (``SHORTCUT_HEADSTART``), plus one row (issue 24 target 4: on long paths an
unbudgeted walk took most of the planner's time; see DEVELOPERS.md,
"Shortcut walk budget"); ``inf`` removes the budget.
``goal_extension_range`` bounds extToGoal to vertices within that
distance of the goal centre (the paper tries from every new vertex; that
is ``inf`` here), because a long exploratory horizon costs ~0.2 ms per
step and would dominate every iteration.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import ParameterError
from ..qp import available_backends
from ..robots import Robot
from ..steering import DEFAULT_STEERING, ClassKGains, SteeringSettings
from ..steering.exploratory import HOLD_PROGRESS

__all__ = [
    "PARAMS",
    "STEERING_PARAMS",
    "ParamSpec",
    "PlannerParams",
    "checked_value",
    "install_accessors",
    "parameter_defaults",
    "parse_string",
    "steering_settings",
]

log = logging.getLogger(__name__)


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
    :data:`~cbf_ompl.steering.DEFAULT_STEERING`, the gains those of the
    robot (:attr:`~cbf_ompl.robots.Robot.default_gains`).

    Raises
    ------
    ParameterError
        On the settings' field (``dt``, not ``time_step``) for a value out
        of range or not suited to the robot.
    """
    d = DEFAULT_STEERING
    own = robot.default_gains
    gains = ClassKGains(values.get("alpha1", own.alpha1), values.get("alpha2", own.alpha2))
    return SteeringSettings(
        dt=values.get("time_step", d.dt),
        gains=gains,
        backend=values.get("qp_backend", d.backend),
        clf_rate=values.get("clf_rate", d.clf_rate),
        slack_weight=values.get("slack_weight", d.slack_weight),
    ).check_for(robot)


def parameter_defaults(table: Mapping[str, ParamSpec], robot: Robot) -> dict[str, Any]:
    """The values a new planner with parameter table ``table`` starts from for ``robot``.

    Each parameter's :attr:`ParamSpec.default`, except the class-K gains
    ``alpha1``/``alpha2``: the robot's own
    (:attr:`~cbf_ompl.robots.Robot.default_gains`; the table's default,
    the paper's 1, is the base robot's). A preset or an explicit value is
    set over these.
    """
    values: dict[str, Any] = {k: spec.default for k, spec in table.items()}
    own = robot.default_gains
    for key, gain in (("alpha1", own.alpha1), ("alpha2", own.alpha2)):
        if key in values:
            values[key] = gain
    return values


#: CBFRRTstar's parameters: name -> spec (suggested ranges as in OMPL's ``params()``).
PARAMS: dict[str, ParamSpec] = {
    "range": ParamSpec(1.5, 0.0, math.inf, "0.1:0.1:5.0", open_low=True),
    "rewire_factor": ParamSpec(6.0, 0.0, math.inf, "1.0:0.5:20.0", open_low=True),
    # Steering parameters: defaults and range checks are SteeringSettings' (STEERING_PARAMS).
    "time_step": ParamSpec(DEFAULT_STEERING.dt, suggested="0.01:0.01:0.2"),
    "exact_max_steps": ParamSpec(100, 1, 100000, "20:10:1000", kind="int"),
    "exact_tolerance": ParamSpec(0.1, 0.0, math.inf, "0.001:0.005:0.5", open_low=True),
    "goal_bias": ParamSpec(0.05, 0.0, 1.0, "0.0:0.05:1.0"),
    # Uniform samples' velocity box as a fraction of the robot's (double
    # integrator): slow targets make exact edges near-straight (docs/robots.md).
    "velocity_sample_fraction": ParamSpec(0.1, 0.0, 1.0, "0.0:0.05:1.0"),
    "goal_extension_range": ParamSpec(4.0, 0.0, math.inf, "1.0:0.5:inf", open_low=True),
    # An extension whose reference point moves less than this [m] adds no vertex (0: the paper's rule).
    "min_extension": ParamSpec(0.05, 0.0, math.inf, "0.0:0.01:0.5"),
    # An exploratory steering ends after this many steps in a row held at a wall: the
    # CBF-QP changed u_OL and the robot's target error fell by < explore_hold_progress [m]
    # (0: never, the paper's full horizon; ExploratorySteering's docstring).
    "explore_hold_steps": ParamSpec(3, 0, 100000, "0:1:50", kind="int"),
    "explore_hold_progress": ParamSpec(HOLD_PROGRESS, 0.0, 1.0, "0.0:5e-4:0.01"),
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
    # Share of non-goal samples drawn from the informed set once a solution
    # exists (cbf_ompl.planning.informed; 0: off, the paper).
    "informed_fraction": ParamSpec(0.5, 0.0, 1.0, "0.0:0.1:1.0"),
    # The goal extension ends at its first state inside the goal (False: at the steering's end, the paper).
    "goal_edge_cut": ParamSpec(True, suggested="0,1", kind="bool"),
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
    # RRT*-Smart style path optimisation (not in the paper; cbf_ompl.planning.shortcut).
    # On by default (issue 24: the path is locally optimised as soon as it
    # improves; run in the core, plan/shortcut.hpp); off in the paper preset.
    "path_shortcut": ParamSpec(True, suggested="0,1", kind="bool"),
    "shortcut_max_steps": ParamSpec(400, 1, 100000, "100:50:2000", kind="int"),
    # What a vertex's cost measures: arc length (the paper's) or arrival time [s] (issue 25).
    "cost": ParamSpec("length", kind="str", suggested="length,arrival_time", choices=("length", "arrival_time")),
    # Moving scenes: a rewire re-timing a subtree of more vertices is refused (plan/retime.hpp).
    "retime_max_subtree": ParamSpec(1000, 1, 10**7, "10:10:100000", kind="int"),
    # The walks' steering steps per steering step of the iterations (the core's
    # budget, plan/shortcut.hpp; inf: none; the reference loop walks unbudgeted).
    "shortcut_share": ParamSpec(0.05, 0.0, math.inf, "0.01:0.01:0.5", open_low=True),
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


# OMPL's string forms of a boolean (its ParamSet takes "0"/"1"; "true"/"false" are common too).
_TRUE, _FALSE = ("1", "true"), ("0", "false")


def parse_string(spec: ParamSpec, key: str, text: str) -> Any:
    """OMPL's string form of a value (``"0.8"``, ``"100"``, ``"1"``/``"true"``) parsed by ``spec``'s kind.

    A ``"str"`` parameter's text is returned as it is (checked against its
    choices afterwards); numbers go through ``float``/``int``, so ``"inf"``
    parses and is then range-checked like ``math.inf``.

    Raises
    ------
    ParameterError
        On ``key`` for text that does not parse as the parameter's kind.
    """
    t = text.strip()
    if spec.kind == "str":
        return t
    if spec.kind == "bool":
        low = t.lower()
        if low in _TRUE:
            return True
        if low in _FALSE:
            return False
        raise ParameterError(key, text, "must be 0, 1, true or false")
    try:
        if spec.kind == "int":
            try:
                return int(t)
            except ValueError:
                f = float(t)  # "1e3"
                if not f.is_integer():
                    raise ValueError(t) from None
                return int(f)
        return float(t)
    except (ValueError, OverflowError):
        raise ParameterError(key, text, f"does not parse as {'an integer' if spec.kind == 'int' else 'a number'}") from None


def checked_value(params: Mapping[str, ParamSpec], key: str, value: Any, *, strings: bool = False) -> Any:
    """``value`` converted to parameter ``key``'s kind, after checking it against its spec.

    Parameters
    ----------
    params, key, value
        The table, the parameter and its value.
    strings
        Whether a string is OMPL's string form of the value
        (:func:`parse_string`; ``set_param`` and ``params().setParam``), or
        is refused for a number or boolean (keyword arguments, properties
        and ``setX``: typed values only, so ``adaptive="false"`` cannot pass
        as True).

    Raises
    ------
    ParameterError
        For an unknown parameter or a value of the wrong kind or outside its range.
    """
    spec = params.get(key)
    if spec is None:
        raise ParameterError(key, value, f"unknown parameter; known: {', '.join(sorted(params))}")
    if strings and isinstance(value, str):
        parsed = parse_string(spec, key, value)
        try:
            return checked_value(params, key, parsed)
        except ParameterError as e:
            raise ParameterError(key, value, e.reason) from None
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
    return v


def _camel(name: str) -> str:
    return "".join(part.capitalize() for part in name.split("_"))


def install_accessors(cls: type) -> None:
    """Give ``cls`` a property and ``setX``/``getX`` per entry of its ``PARAMS``.

    Both Python and OMPL naming conventions then work (OMPL's ``params()``
    is not bound in the wheel); each goes through ``set_param``/``get_param``.
    """
    for key in cls.PARAMS:

        def getter(self: Any, _k: str = key) -> Any:
            return self.get_param(_k)

        def setter(self: Any, value: Any, _k: str = key) -> None:
            self._set(_k, value, strings=False)  # typed values, as the keyword arguments

        getter.__doc__ = f"Parameter ``{key}`` (see :attr:`CBFRRTstar.PARAMS`)."
        setattr(cls, key, property(getter, setter, doc=getter.__doc__))
        setattr(cls, "get" + _camel(key), getter)
        setattr(cls, "set" + _camel(key), setter)


class PlannerParams:
    """OMPL's ``ParamSet`` interface over a planner's parameter table (``planner.params()``).

    The wheel binds no ``ParamSet``, so ``ob.Planner.params()`` raises
    ``TypeError``; this object gives Python the same calls. Values are
    strings, as in OMPL, parsed by each parameter's type.

    Parameters
    ----------
    planner
        An object with ``PARAMS``, ``set_param`` and ``get_param``.
    """

    def __init__(self, planner: Any) -> None:
        self._planner = planner

    def setParam(self, key: str, value: Any) -> bool:  # noqa: N802 - OMPL's name
        """Set ``key`` from its string form; False (and an error logged) when refused, as OMPL's ``ParamSet``."""
        try:
            self._planner.set_param(key, value if isinstance(value, str) else str(value))
        except ParameterError as e:
            log.error("%s", e)
            return False
        return True

    def getParam(self, key: str) -> str:  # noqa: N802 - OMPL's name
        """The value of ``key`` in OMPL's string form (``"1"``/``"0"`` for booleans).

        Raises
        ------
        ParameterError
            For an unknown parameter (OMPL's out-parameter form has no Python equivalent).
        """
        value = self._planner.get_param(key)
        if isinstance(value, bool):
            return "1" if value else "0"
        return value if isinstance(value, str) else repr(value)

    def hasParam(self, key: str) -> bool:  # noqa: N802 - OMPL's name
        """Whether ``key`` is a parameter."""
        return key in self._planner.PARAMS

    def getParamNames(self) -> list[str]:  # noqa: N802 - OMPL's name
        """Parameter names, sorted."""
        return sorted(self._planner.PARAMS)

    def getParams(self) -> dict[str, str]:  # noqa: N802 - OMPL's name
        """Every parameter in its string form."""
        return {k: self.getParam(k) for k in self.getParamNames()}

    def size(self) -> int:
        """Number of parameters."""
        return len(self._planner.PARAMS)
