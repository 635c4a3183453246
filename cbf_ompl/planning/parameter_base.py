"""The parameter API of a CBF-RRT* planner: ``set_param``/``get_param``, OMPL's ``params()``, settings.

:class:`ParameterBase` sits between :class:`~cbf_ompl.planning.run_statistics.RunStatisticsBase`
and :class:`~cbf_ompl.planning.problem.ProblemBase` in the planner's one
inheritance chain (a Python class cannot derive from an OMPL class and
another Python class, see DEVELOPERS.md). The table, the checks and the
string forms are in :mod:`cbf_ompl.planning.parameters`.

It expects the subclass to define ``PARAMS`` and to set ``_values``,
``robot``, ``adaptive``, ``rewire`` and the lazily rebuilt ``_explore``,
``_exact``, ``_shortcutter``, ``_loop`` and ``_vss``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

from ..exceptions import ParameterError
from .parameters import STEERING_PARAMS, ParamSpec, PlannerParams, checked_value, steering_settings
from .run_statistics import RunStatisticsBase

__all__ = [
    "ParameterBase",
    "checked_params",
]


def _checked(table: Mapping[str, ParamSpec], values: Mapping[str, Any], robot: Any, key: str, value: Any,
             strings: bool) -> Any:
    """``value`` of ``key`` as ``set_param`` stores it, given the planner's current ``values``; or ParameterError."""
    v = checked_value(table, key, value, strings=strings)
    if key in STEERING_PARAMS:
        # The settings' own checks, the cross-field alpha1 * dt <= 1 among them.
        try:
            steering_settings({**values, key: v}, robot)
        except ParameterError as e:
            same = e.field == STEERING_PARAMS[key]
            raise ParameterError(key, value, e.reason if same else str(e)) from None
    return v


def checked_params(
    table: Mapping[str, ParamSpec], robot: Any, start: Mapping[str, Any], params: Mapping[str, Any]
) -> dict[str, Any]:
    """``start`` with ``params`` set one after the other as ``set_param`` sets them (no planner needed).

    Raises
    ------
    ParameterError
        The first one ``set_param`` would raise.
    """
    values = dict(start)
    for key, value in params.items():
        values[key] = _checked(table, values, robot, key, value, True)
    return values


class ParameterBase(RunStatisticsBase):
    """Parameter access of a CBF-RRT* planner (see the module docstring)."""

    PARAMS: ClassVar[dict[str, ParamSpec]]
    _values: dict[str, Any]

    def set_param(self, key: str, value: Any) -> None:
        """Set parameter ``key`` after validating it.

        ``value`` may also be OMPL's string form (``set_param("range",
        "0.8")``, ``"1"``/``"true"`` for a boolean): it is parsed by the
        parameter's type. The keyword arguments of the constructor, the
        properties and the ``setX`` accessors take typed values only.

        Raises
        ------
        ParameterError
            For an unknown parameter, a string that does not parse, or a
            value outside its range.
        """
        # Through the class: ExactCLFCBFQP borrows this method for its own table.
        ParameterBase._set(self, key, value, strings=True)

    def params(self) -> PlannerParams:
        """OMPL's ``params()`` for this planner: ``setParam(name, "value")``, ``getParam(name)``, ...

        The wheel's own ``ob.Planner.params()`` raises ``TypeError`` (no
        ``ParamSet`` binding); this one works on the planner's table.
        """
        return PlannerParams(self)

    def _set(self, key: str, value: Any, *, strings: bool) -> None:
        v = _checked(self.PARAMS, self._values, self.robot, key, value, strings)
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
