"""OMPL-style planner and robot settings given as ``NAME=VALUE`` text (the CLI's ``--param``).

OMPL planners declare their settings in a ``ParamSet`` (``range``,
``goal_bias``, ...), which ``ompl.tools.Benchmark`` records in every
planner's configuration. The 2.0.1 wheel gives Python no ``ParamSet``
(``planner.params()`` raises ``TypeError`` even for ``og.RRTstar``), but it
binds the per-parameter setters (``setRange``, ``setGoalBias``, ...).
:data:`STOCK_PARAMS` maps the OMPL names of the stock planners of the
registry to those setters, with an admissible range for each value (OMPL's
own suggested ranges are hints, not checks). Our planners take
:attr:`cbf_ompl.planning.planner.CBFRRTstar.PARAMS`.

:func:`resolve_planner_params` turns ``NAME=VALUE`` texts into typed values
per registry planner, before any planning: ``NAME=VALUE`` applies to every
planner of the run that has the parameter, ``PLANNER.NAME=VALUE`` (a
registry name) to that one only. Unknown names and out-of-range values
raise :class:`~cbf_ompl.exceptions.ParameterError`.
"""

from __future__ import annotations

import inspect
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..exceptions import ParameterError

__all__ = [
    "STOCK_PARAMS",
    "StockParam",
    "apply_stock_params",
    "config_entries",
    "parse_assignments",
    "parse_robot_params",
    "planner_param_values",
    "resolve_planner_params",
    "stock_param_table",
]

log = logging.getLogger(__name__)

_TRUE = ("1", "true", "yes", "on")
_FALSE = ("0", "false", "no", "off")


@dataclass(frozen=True)
class StockParam:
    """One OMPL planner parameter reached through its bound setter.

    Attributes
    ----------
    setter, getter
        Names of the bound methods (e.g. ``"setRange"``, ``"getRange"``).
    kind
        ``"float"``, ``"int"`` or ``"bool"``.
    low, high
        Admissible range (inclusive unless ``open_low``).
    open_low
        Whether ``low`` itself is excluded.
    """

    setter: str
    getter: str
    kind: str = "float"
    low: float = -math.inf
    high: float = math.inf
    open_low: bool = False


def _p(
    name: str, kind: str = "float", low: float = -math.inf, high: float = math.inf, open_low: bool = False
) -> StockParam:
    return StockParam("set" + name, "get" + name, kind, low, high, open_low)


_FLAG = {"kind": "bool"}
_RANGE = _p("Range", low=0.0, open_low=True)  # 0 would mean "OMPL picks one": give a length
_GOAL_BIAS = _p("GoalBias", low=0.0, high=1.0)
_REWIRE = _p("RewireFactor", low=0.0, open_low=True)
_RRT = {"range": _RANGE, "goal_bias": _GOAL_BIAS, "intermediate_states": _p("IntermediateStates", **_FLAG)}
_RRTSTAR_COMMON = {
    "range": _RANGE,
    "goal_bias": _GOAL_BIAS,
    "rewire_factor": _REWIRE,
    "use_k_nearest": _p("KNearest", **_FLAG),
    "delay_collision_checking": _p("DelayCC", **_FLAG),
    "prune_threshold": _p("PruneThreshold", low=0.0, high=1.0),
    "ordered_sampling": _p("OrderedSampling", **_FLAG),
    "ordering_batch_size": _p("BatchSize", kind="int", low=1),
    "number_sampling_attempts": _p("NumSamplingAttempts", kind="int", low=1),
}

#: OMPL class name -> OMPL parameter name -> :class:`StockParam`; the names
#: are the ones OMPL's Benchmark records for these planners (checked by
#: ``tests/test_planner_params.py``). Space-information settings that OMPL
#: lists with them (``longest_valid_segment_fraction``, ``projection.*``) are
#: not planner parameters and are left out, and so are three of BIT*'s:
#: ``delay_rewiring_to_first_solution`` and ``use_strict_queue_ordering``
#: have no effect (OMPL warns on every get and set), and
#: ``use_k_nearest = 0`` renames the planner from ``kBITstar`` to
#: ``BITstar``, which the registry's label would no longer match.
STOCK_PARAMS: dict[str, dict[str, StockParam]] = {
    "RRT": _RRT,
    "RRTConnect": {"range": _RANGE, "intermediate_states": _p("IntermediateStates", **_FLAG)},
    "control.RRT": {"goal_bias": _GOAL_BIAS, "intermediate_states": _p("IntermediateStates", **_FLAG)},
    "RRTstar": {
        **_RRTSTAR_COMMON,
        "tree_pruning": _p("TreePruning", **_FLAG),
        "pruned_measure": _p("PrunedMeasure", **_FLAG),
        "informed_sampling": _p("InformedSampling", **_FLAG),
        "sample_rejection": _p("SampleRejection", **_FLAG),
        "new_state_rejection": _p("NewStateRejection", **_FLAG),
        "use_admissible_heuristic": _p("AdmissibleCostToCome", **_FLAG),
        "focus_search": _p("FocusSearch", **_FLAG),
    },
    "InformedRRTstar": dict(_RRTSTAR_COMMON),
    "BITstar": {
        "rewire_factor": _REWIRE,
        "samples_per_batch": _p("SamplesPerBatch", kind="int", low=1),
        "use_graph_pruning": _p("Pruning", **_FLAG),
        "prune_threshold_as_fractional_cost_change": _p("PruneThresholdFraction", low=0.0, high=1.0),
        "use_just_in_time_sampling": _p("JustInTimeSampling", **_FLAG),
        "drop_unconnected_samples_on_prune": _p("DropSamplesOnPrune", **_FLAG),
        "stop_on_each_solution_improvement": _p("StopOnSolnImprovement", **_FLAG),
        "find_approximate_solutions": _p("ConsiderApproximateSolutions", **_FLAG),
    },
}


def stock_param_table(planner_cls: type) -> dict[str, StockParam]:
    """The :data:`STOCK_PARAMS` entry of an OMPL planner class (empty if none)."""
    key = planner_cls.__name__
    if planner_cls.__module__.endswith("control"):
        key = f"control.{key}"
    return STOCK_PARAMS.get(key, {})


def parse_assignments(items: Sequence[str] | None, option: str) -> dict[str, str]:
    """``["NAME=VALUE", ...]`` as an ordered ``{NAME: VALUE}``.

    Raises
    ------
    ParameterError
        On field ``option`` for an item without ``=``, an empty name or
        value, or a name given twice.
    """
    out: dict[str, str] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name or not value:
            raise ParameterError(option, item, "expected NAME=VALUE")
        if name in out:
            raise ParameterError(option, item, f"{name} is given twice")
        out[name] = value
    return out


def _convert(field: str, text: Any, kind: str, choices: Sequence[str] = ()) -> Any:
    """Text (or an already typed value) as a value of ``kind``."""
    if not isinstance(text, str):
        return text
    if kind == "str":
        if choices and text not in choices:
            raise ParameterError(field, text, f"must be one of {list(choices)}")
        return text
    if kind == "bool":
        low = text.lower()
        if low in _TRUE or low in _FALSE:
            return low in _TRUE
        raise ParameterError(field, text, "must be a bool: 0/1, true/false")
    try:
        number = float(text)
    except ValueError:
        raise ParameterError(field, text, f"must be {'an integer' if kind == 'int' else 'a number'}") from None
    if kind == "int":
        if not number.is_integer():
            raise ParameterError(field, text, "must be an integer")
        return int(number)
    return number


def _check_stock(field: str, value: Any, spec: StockParam) -> Any:
    v = _convert(field, value, spec.kind)
    if spec.kind == "bool":
        if not isinstance(v, bool):
            raise ParameterError(field, value, "must be a bool: 0/1, true/false")
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ParameterError(field, value, "must be a number")
    if math.isnan(v) or v < spec.low or v > spec.high or (spec.open_low and v == spec.low):
        lo = "(" if spec.open_low else "["
        raise ParameterError(field, value, f"must be in {lo}{spec.low:g}, {spec.high:g}]")
    return int(v) if spec.kind == "int" else float(v)


def _known_params(spec: Any, planner_cls: type | None) -> dict[str, Any]:
    """Parameter name -> its spec, for a registry :class:`~cbf_ompl.app.planners.PlannerSpec`."""
    from .planners import ExactFactory, OursFactory

    if isinstance(spec.factory, (OursFactory, ExactFactory)):
        # The planner's own table (the exact planner's is not CBF-RRT*'s).
        return dict(spec.factory.parameter_start()[0])
    return dict(stock_param_table(planner_cls)) if planner_cls is not None else {}


def _typed(field: str, value: Any, pspec: Any) -> Any:
    if isinstance(pspec, StockParam):
        return _check_stock(field, value, pspec)
    # Our planners validate ranges themselves in set_param; here only the type.
    return _convert(field, value, pspec.kind, pspec.choices)


def resolve_planner_params(
    planners: Sequence[str], assignments: Mapping[str, Any], option: str = "--param"
) -> dict[str, dict[str, Any]]:
    """Typed parameter values for each registry planner of a run.

    Parameters
    ----------
    planners
        Registry names (:func:`cbf_ompl.app.planners.planner_names`).
    assignments
        ``NAME`` or ``PLANNER.NAME`` -> value (text, as from
        :func:`parse_assignments`, or already typed).
    option
        The option name for error messages.

    Returns
    -------
    dict
        Registry name -> ``{parameter: typed value}`` (every planner of
        ``planners`` has an entry, possibly empty).

    Raises
    ------
    ParameterError
        For a name no planner of the run has, a ``PLANNER.`` prefix that is
        not one of ``planners``, or a value of the wrong type or range (for
        our planners the range is checked when the planner is built, see
        :func:`cbf_ompl.app.planners.check_planner_params`).
    """
    from .planners import get_spec, stock_class

    specs = {name: get_spec(name) for name in planners}
    known = {name: _known_params(s, stock_class(s)) for name, s in specs.items()}
    out: dict[str, dict[str, Any]] = {name: {} for name in planners}
    for key, value in assignments.items():
        scope, dot, pname = key.rpartition(".")
        targets = [scope] if dot else list(planners)
        if dot and scope not in specs:
            reason = f"{scope!r} is not a planner of this run ({', '.join(planners)})"
            raise ParameterError(option, f"{key}={value}", reason)
        hits = [t for t in targets if pname in known[t]]
        if not hits:
            names = sorted({n for t in targets for n in known[t]})
            where = ", ".join(targets)
            reason = f"unknown parameter of {where}; known: {', '.join(names) or 'none'}"
            raise ParameterError(option, f"{key}={value}", reason)
        for t in targets:
            if t not in hits:
                log.info("%s has no parameter %s; %s=%s not applied to it", t, pname, key, value)
        for t in hits:
            out[t][pname] = _typed(f"{option} {t}.{pname}", value, known[t][pname])
    return out


def apply_stock_params(planner: Any, params: Mapping[str, Any]) -> None:
    """Set OMPL parameters on a stock planner through their bound setters.

    Raises
    ------
    ParameterError
        For a name the planner's class does not have in :data:`STOCK_PARAMS`,
        a bad value, or a setter that OMPL refuses (its C++ exception).
    """
    table = stock_param_table(type(planner))
    for name, value in params.items():
        pspec = table.get(name)
        if pspec is None:
            known = ", ".join(sorted(table)) or "none"
            raise ParameterError(name, value, f"unknown parameter of {type(planner).__name__}; known: {known}")
        v = _check_stock(name, value, pspec)
        try:
            getattr(planner, pspec.setter)(v)
        except (RuntimeError, TypeError, ValueError) as e:
            raise ParameterError(name, value, f"refused by OMPL: {e}") from e


def planner_param_values(planner: Any) -> dict[str, Any]:
    """Every parameter of a planner with its current value (ours: ``settings()``; stock: the getters)."""
    settings = getattr(planner, "settings", None)
    if callable(settings):
        return dict(settings())
    out: dict[str, Any] = {}
    for name, pspec in sorted(stock_param_table(type(planner)).items()):
        value = getattr(planner, pspec.getter)()
        out[name] = bool(value) if pspec.kind == "bool" else value
    return out


def _ompl_text(value: Any) -> str:
    # OMPL writes booleans as 0/1; repr keeps every digit of a float.
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def config_entries(planner_values: Mapping[str, Any], robot_values: Mapping[str, Any]) -> dict[str, str]:
    """Benchmark ``common`` entries, as OMPL writes a planner's ``ParamSet``: ``name = value``.

    Robot parameters get the prefix ``robot.`` (OMPL's dotted style, as in
    ``projection.cellsize.0``).
    """
    out = {str(k): _ompl_text(v) for k, v in planner_values.items()}
    out.update({f"robot.{k}": _ompl_text(v) for k, v in robot_values.items()})
    return out


def parse_robot_params(robot: str, assignments: Mapping[str, Any], option: str = "--robot-param") -> dict[str, Any]:
    """Typed keyword parameters of a robot class from ``NAME=VALUE`` texts.

    Types follow the annotations (or defaults) of the robot class's
    constructor; the values themselves are checked by
    :func:`cbf_ompl.robots.make_robot`.

    Raises
    ------
    ParameterError
        For an unknown robot, an unknown parameter name or a value of the
        wrong type.
    """
    from ..robots import ROBOTS, make_robot

    cls = ROBOTS.get(robot)
    if cls is None:
        make_robot(robot)  # raises the registry's error for the unknown name
    signature = inspect.signature(cls).parameters
    out: dict[str, Any] = {}
    for name, value in assignments.items():
        param = signature.get(name)
        if name == "dim":
            # The workspace dimension is the scene's (robot_for_scene), not a parameter.
            raise ParameterError(option, f"{name}={value}", "the robot's dimension is the scene's (the number of ranges in its bounds)")
        if param is None or param.kind not in (param.KEYWORD_ONLY, param.POSITIONAL_OR_KEYWORD):
            known = ", ".join(p for p in signature if p not in ("self", "dim"))
            raise ParameterError(option, f"{name}={value}", f"unknown parameter of {robot}; known: {known}")
        # The annotation ("float" under postponed evaluation) says the type; else the default's type.
        kind = param.annotation if param.annotation in ("float", "int", "bool", "str") else None
        if kind is None:
            kinds = ((bool, "bool"), (int, "int"), (str, "str"))  # bool before int: a bool is an int
            kind = next((k for t, k in kinds if isinstance(param.default, t)), "float")
        out[name] = _convert(f"{option} {name}", value, kind)
    return out
