r"""The steering settings: one frozen dataclass, one default and one check per parameter.

:class:`SteeringSettings` holds every parameter that the CBF-QP filter, both
lockstep steerings (:class:`~cbf_ompl.steering.ExploratorySteering`,
:class:`~cbf_ompl.steering.ExactSteering`), the native core's steering and
the :class:`~cbf_ompl.ompl_edge.propagator.CbfQpPropagator` share. Each field has its
default here and its range check in :meth:`SteeringSettings.__post_init__`;
the planners' parameter tables (:attr:`cbf_ompl.planning.planner.CBFRRTstar.PARAMS`)
take their defaults from :data:`DEFAULT_STEERING` and validate a new value by
building the settings, so no default and no range check is written twice.

The one check that needs the robot, :math:`\alpha_1 \Delta t \le 1` for
relative-degree-1 robots, is :meth:`SteeringSettings.check_for`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import ParameterError
from ..robots import Robot
from ..robots.base import check_finite, check_positive

__all__ = [
    "ClassKGains",
    "DEFAULT_STEERING",
    "MAX_TIME_STEP",
    "SettingsView",
    "SteeringSettings",
]

#: Largest admissible integration step [s] (the planners' ``time_step`` range).
MAX_TIME_STEP = 1.0


@dataclass(frozen=True)
class ClassKGains:
    r"""Linear class-K gains :math:`\alpha_1, \alpha_2` of the HOCBF (1/s).

    The paper's Example 1 uses :math:`\alpha_1(h) = h`, i.e. ``alpha1 = 1``,
    the default of both. Suggested range: ``(0, 1/dt]`` each; larger values
    let the robot get closer to obstacles faster. Each must be finite and
    positive (:class:`~cbf_ompl.exceptions.ParameterError` on field
    ``"alpha1"`` or ``"alpha2"`` otherwise).
    """

    alpha1: float = 1.0
    alpha2: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "alpha1", check_positive("alpha1", self.alpha1))
        object.__setattr__(self, "alpha2", check_positive("alpha2", self.alpha2))


@dataclass(frozen=True)
class SteeringSettings:
    r"""Parameters of the CBF-QP filter and the steering built on it.

    Attributes
    ----------
    dt
        Integration step :math:`\Delta t` [s], in ``(0, MAX_TIME_STEP]``;
        default 0.05, suggested ``[0.01, 0.2]``. The paper is silent; the
        authors' code uses 0.1 (the ``paper`` preset), the default's shorter
        steps give smoother edges and let the safety gate refuse less.
    gains
        HOCBF class-K gains (:class:`ClassKGains`; default
        :math:`\alpha_1 = \alpha_2 = 1`, the paper's; the planners and the
        steering classes start from the robot's own,
        :attr:`~cbf_ompl.robots.Robot.default_gains`, :meth:`defaults_for`).
    backend
        QP backend name (``"daqp"`` default, ``"proxqp"``, or a qpsolvers
        name); checked when a filter is built
        (:func:`cbf_ompl.qp.get_backend` raises
        :class:`~cbf_ompl.exceptions.BackendError` for one that is unknown or
        not installed).
    margin
        Barrier margin, ``>= 0``: the rows keep :math:`h \ge` ``margin``.
        Default ``1e-8``, ten times the gate's strict floor
        (:data:`~cbf_ompl.geometry.barriers.STRICT_FLOOR`), not 0: the
        discrete CBF condition lets :math:`h` decay geometrically towards the
        margin, and with margin 0 it reached the floor, where the gate then
        refuses every step that moves the reference point towards the
        obstacle at all. A unicycle vertex pressed onto an obstacle that way
        had no admissible exit, and such vertices, nearest to most samples,
        stalled the tree: on the 5,000-circle field of
        ``benchmarks/perf.py`` (seed 3, 1,500 iterations) 109 vertices with
        margin 0 against 1,501 with ``1e-8``; on ``paper`` (6,000 iterations)
        6,702 against 6,709 vertices with the same best cost, 17.945 m.
        At and below the margin the rows keep :math:`\min(h, 10^{-13})`
        instead of :math:`h - \text{margin}` (:func:`~cbf_ompl.steering.cbf_qp.barrier_constraints`),
        so a state the user starts there is not forced outwards.
    clf_rate
        :math:`c_3` of the CLF row of exact steering, ``> 0``; suggested
        ``(0, 10]``. Default 2, not the paper's 1 (the ``paper`` preset): in
        free-space tests with 1.5 m targets, :math:`c_3 = 1` needed ~150
        steps and missed targets at 80, :math:`c_3 = 4` reached fastest but
        with up to 25% longer arcs, while 2 reached every target in ~70-80
        steps with arcs within 15% of the straight line. It is the planner's
        default since that measurement, and now every steering's.
    slack_weight
        :math:`w_\delta`, weight of :math:`\delta^2` in the CLF-CBF-QP cost,
        ``> 0``; suggested ``[1, 1e6]``. The paper uses 1; the default 1e3
        keeps the closed loop converging exponentially down to errors of
        about :math:`1/\sqrt{4 w_\delta}` (with weight 1 the CLF solution
        decays like :math:`\|e\|^3` near the target and exact steering
        stalls).
    max_backtracks
        Input halvings tried when a step fails the safety gate, an integer
        ``>= 0``; default 4.

    Raises
    ------
    ParameterError
        On construction, naming the field and the value, for any value out
        of range (the gains are checked by :class:`ClassKGains`).

    Notes
    -----
    Numbers are stored as Python floats and ints, so settings compare equal
    and hash alike whatever numeric type they were given in.
    """

    dt: float = 0.05
    gains: ClassKGains = field(default_factory=ClassKGains)
    backend: str = "daqp"
    margin: float = 1e-8
    clf_rate: float = 2.0
    slack_weight: float = 1e3
    max_backtracks: int = 4

    def __post_init__(self) -> None:
        dt = check_positive("dt", self.dt)
        if dt > MAX_TIME_STEP:
            raise ParameterError("dt", self.dt, f"must be in (0, {MAX_TIME_STEP}]")
        if not isinstance(self.gains, ClassKGains):
            raise ParameterError("gains", self.gains, "must be a ClassKGains")
        if not isinstance(self.backend, str) or not self.backend:
            raise ParameterError("backend", self.backend, "must be a QP backend name")
        margin = check_finite("margin", self.margin)
        if margin < 0.0:
            raise ParameterError("margin", self.margin, "must be >= 0")
        clf_rate = check_positive("clf_rate", self.clf_rate)
        slack_weight = check_positive("slack_weight", self.slack_weight)
        mb = self.max_backtracks
        if not isinstance(mb, (int, np.integer)) or isinstance(mb, bool) or mb < 0:
            raise ParameterError("max_backtracks", mb, "must be a non-negative integer")
        for name, value in (("dt", dt), ("margin", margin), ("clf_rate", clf_rate), ("slack_weight", slack_weight)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "max_backtracks", int(mb))

    @classmethod
    def defaults_for(cls, robot: Robot) -> SteeringSettings:
        """:data:`DEFAULT_STEERING` with ``robot``'s class-K gains (``robot.default_gains``)."""
        gains = robot.default_gains
        if gains == DEFAULT_STEERING.gains:
            return DEFAULT_STEERING
        return dataclasses.replace(DEFAULT_STEERING, gains=gains)

    @classmethod
    def build(
        cls, settings: SteeringSettings | None = None, *, robot: Robot | None = None, **overrides: Any
    ) -> SteeringSettings:
        """``settings`` (default: :data:`DEFAULT_STEERING`, or :meth:`defaults_for` ``robot``) with fields replaced.

        The keyword construction of the steering classes, the filter and
        the propagator (``ExactSteering(robot, barriers, dt=0.1)``) comes
        here, so it takes the same checks. An override of None leaves the
        field as it is; an unknown name raises ``TypeError``. Given
        settings are kept as they are, whatever the robot.
        """
        if settings is None:
            base = DEFAULT_STEERING if robot is None else cls.defaults_for(robot)
        else:
            base = settings
        if not isinstance(base, SteeringSettings):
            raise ParameterError("settings", settings, "must be a SteeringSettings")
        given = {k: v for k, v in overrides.items() if v is not None}
        return dataclasses.replace(base, **given) if given else base

    def check_for(self, robot: Robot) -> SteeringSettings:
        r"""``self`` if it suits ``robot``, else :class:`~cbf_ompl.exceptions.ParameterError` on ``"alpha1"``.

        A relative-degree-1 robot needs :math:`\alpha_1 \Delta t \le 1`: then
        the discrete-time condition :math:`h(p + u\Delta t) \ge (1 -
        \alpha_1\Delta t) h(p)` keeps :math:`h \ge 0` over a step (for the
        single integrator the safety gate then never fires). The double
        integrator's HOCBF has no such condition.
        """
        if robot.relative_degree == 1 and self.gains.alpha1 * self.dt > 1.0:
            raise ParameterError(
                "alpha1",
                self.gains.alpha1,
                f"alpha1 * dt must be <= 1 for a relative-degree-1 robot (dt = {self.dt} s, a planner's time_step)",
            )
        return self


#: The defaults of every steering parameter (the planners' parameter tables read theirs from it).
DEFAULT_STEERING = SteeringSettings()


class SettingsView:
    """Read-only attributes of an object's :class:`SteeringSettings` (its ``settings``).

    The filter and the steerings keep their settings in one place and show
    the fields as attributes (``steer.dt``, ``filter.clf_rate``), so no copy
    can drift from the settings it came from.
    """

    settings: SteeringSettings

    @property
    def dt(self) -> float:
        """Integration step [s] (``settings.dt``)."""
        return self.settings.dt

    @property
    def gains(self) -> ClassKGains:
        """HOCBF class-K gains (``settings.gains``)."""
        return self.settings.gains

    @property
    def margin(self) -> float:
        """Barrier margin (``settings.margin``)."""
        return self.settings.margin

    @property
    def clf_rate(self) -> float:
        """:math:`c_3` of the CLF row (``settings.clf_rate``)."""
        return self.settings.clf_rate

    @property
    def slack_weight(self) -> float:
        r""":math:`w_\delta` of the CLF-CBF-QP cost (``settings.slack_weight``)."""
        return self.settings.slack_weight

    @property
    def max_backtracks(self) -> int:
        """Input halvings tried when a step fails the gate (``settings.max_backtracks``)."""
        return self.settings.max_backtracks
