r"""OMPL state propagators: CBF-QP-filtered (CBF-RRT) and plain.

:class:`CbfQpPropagator` is a callable with OMPL's ``StatePropagatorFn``
signature ``(start, control, duration, result)``, to be passed to
``oc.SimpleSetup.setStatePropagator``. It treats the OMPL control as the
*nominal* physical input :math:`w_{nom}` and integrates the robot for
``duration`` in sub-steps of at most ``dt``; each sub-step applies the
CBF-QP-filtered input closest to :math:`w_{nom}` through the safety gate of
:meth:`cbf_ompl.steering.ExploratorySteering.safe_step`. With such a
propagator, any OMPL control planner (``oc.RRT``, ``oc.KPIECE1``, ...) grows
its tree only through safe motions: this is the CBF-RRT of Yang et al.
when used with ``oc.RRT``.

With ``cbf=False`` the same class is the *plain* propagator: it integrates
:math:`w_{nom}` exactly (:meth:`cbf_ompl.robots.Robot.integrate`) and leaves
collisions to OMPL's validity checker.

The propagator never raises into OMPL. An exception that escaped a Python
callback would abort ``ompl.tools.Benchmark`` (which only catches C++
``std::runtime_error``), so every exception is caught, logged once per
exception type, counted in :attr:`CbfQpPropagator.errors`, and the start
state is written into ``result`` (OMPL sees a motion that does not move).
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from ..exceptions import ParameterError
from ..robots import Robot
from ..robots.base import FloatArray
from ..geometry.scene import Scene
from .space_checks import check_space_information, check_state_space
from ..steering import ExploratorySteering, SteeringSettings, SteerStatus

__all__ = [
    "CbfQpPropagator",
]

log = logging.getLogger(__name__)

# Slack in the sub-step count: a duration that is a whole multiple of dt up
# to rounding (e.g. 3 * 0.05 = 0.15000000000000002) must not get an extra
# sub-step.
_STEP_SLACK = 1e-9
# safe_step accepts steps up to dt * (1 + 1e-12); stay safely inside that.
_DT_TOLERANCE = 1e-12
_RUNNING = int(SteerStatus.RUNNING)


class CbfQpPropagator:
    r"""OMPL state propagator that filters the nominal input through the CBF-QP.

    Parameters
    ----------
    scene
        The scene; its barriers (obstacles and bounds) define the safe set.
    robot
        The robot model.
    settings
        :class:`~cbf_ompl.steering.SteeringSettings` of the filter (default:
        the defaults). Its ``dt`` is the largest integration sub-step [s];
        use the OMPL propagation step size, so that every OMPL propagation
        step is one CBF-QP step. The plain propagator uses only ``dt``.
    cbf
        True (default): CBF-QP-filtered propagation. False: plain exact
        integration of the nominal input, no filter.
    state_space
        Optional OMPL state space, checked against the robot and the scene
        (:func:`cbf_ompl.ompl_edge.space_checks.check_state_space`) and used as a last
        resort to copy the start into ``result`` when the start itself
        cannot be read.
    si
        Optional ``oc.SpaceInformation`` the propagator is for: its state
        and control spaces are checked against the robot and the scene
        (:func:`cbf_ompl.ompl_edge.space_checks.check_space_information`), and its
        state space stands in for ``state_space`` if that is not given.
    **overrides
        Fields of ``settings`` to replace, e.g. ``dt=0.1``, ``gains=...``,
        ``backend="proxqp"``.

    Attributes
    ----------
    steering
        The :class:`~cbf_ompl.steering.ExploratorySteering` whose
        ``safe_step`` filters each sub-step (None when ``cbf`` is False).
    calls
        Number of propagator calls.
    steps
        Sub-steps integrated (CBF: sent through the safety gate, refused
        ones included; plain: exact integrations).
    qp_solves
        Sub-steps that needed the QP (those whose nominal input already
        satisfies every row need none; see :class:`cbf_ompl.steering.Trajectory`).
    refused_steps
        Sub-steps refused by the CBF-QP (infeasible) or the safety gate;
        the motion stopped at the last safe state.
    errors
        Calls that raised internally (start written into ``result``).

    Raises
    ------
    ParameterError
        For a settings value out of range, settings that do not suit the
        robot (:math:`\alpha_1 \Delta t > 1` for a relative-degree-1 robot),
        or ``state_space`` / ``si`` do not fit the robot and the scene.
    BackendError
        If the QP backend is unknown or not installed.

    Notes
    -----
    OMPL calls the propagator once per propagation step with
    ``duration`` equal to the step size, so with ``dt`` equal to the step
    size each call is one sub-step. A sub-step of a longer ``duration``
    is ``duration / ceil(duration / dt)``. A non-positive ``duration``
    moves nothing in CBF mode (the filter cannot run backwards in time);
    the plain propagator integrates it exactly.

    Only :class:`Exception` is caught: ``KeyboardInterrupt`` and
    ``SystemExit`` still propagate, so that Ctrl-C can interrupt a solve.

    **Replaying a planned path.** ``oc.PathControl::check`` (and OMPL
    users) replay a path by calling this propagator from each recorded
    state with its control. A control that meets the CBF-QP's rows at its
    state is returned by the filter unchanged and then passes the same gate,
    so it reproduces the recorded step; CBF-RRT*'s control paths consist of
    such controls, one per propagation step
    (:mod:`cbf_ompl.ompl_edge.control_path`). A control that breaks a row is
    replaced by the nearest admissible input, as for any nominal input.
    """

    def __init__(
        self,
        scene: Scene,
        robot: Robot,
        *,
        settings: SteeringSettings | None = None,
        cbf: bool = True,
        state_space: Any = None,
        si: Any = None,
        **overrides: Any,
    ) -> None:
        if si is not None:
            check_space_information(si, scene, robot)
            state_space = si.getStateSpace() if state_space is None else state_space
        if state_space is not None:
            check_state_space(state_space, scene, robot)
        self.scene = scene
        self.robot = robot
        #: The :class:`~cbf_ompl.steering.SteeringSettings` of the filter.
        self.settings = SteeringSettings.build(settings, robot=robot, **overrides)
        self.dt = self.settings.dt
        if not isinstance(cbf, (bool, np.bool_)):
            raise ParameterError("cbf", cbf, "must be True or False")
        self.cbf = bool(cbf)
        self.state_space = state_space
        self.steering: ExploratorySteering | None = None
        if self.cbf:
            self.steering = ExploratorySteering(robot, scene.barriers(), self.settings)
        # Looked up once: the propagator runs 1e4-1e5 times per solve.
        self._read_state = robot.state_from_ompl
        self._read_control = robot.control_from_ompl
        self._write_state = robot.state_to_ompl
        self._integrate = robot.integrate
        self._input_to_control = robot.input_to_control
        self._max_step = self.dt * (1.0 + _DT_TOLERANCE)
        self._logged: set[str] = set()
        self.calls = 0
        self.steps = 0
        self.qp_solves = 0
        self.refused_steps = 0
        self.errors = 0

    def reset_counters(self) -> None:
        """Set every counter (:attr:`calls`, :attr:`steps`, ...) back to 0."""
        self.calls = 0
        self.steps = 0
        self.qp_solves = 0
        self.refused_steps = 0
        self.errors = 0

    def counters(self) -> dict[str, int]:
        """The counters as a dict (``calls``, ``steps``, ``qp_solves``, ``refused_steps``, ``errors``)."""
        return {
            "calls": self.calls,
            "steps": self.steps,
            "qp_solves": self.qp_solves,
            "refused_steps": self.refused_steps,
            "errors": self.errors,
        }

    def __repr__(self) -> str:
        mode = "cbf" if self.cbf else "plain"
        return f"CbfQpPropagator({self.robot.name!r}, scene={self.scene.name!r}, dt={self.dt}, mode={mode})"

    # ------------------------------------------------------------ OMPL hook
    def __call__(self, start: Any, control: Any, duration: float, result: Any) -> None:
        """Propagate ``start`` under ``control`` for ``duration`` seconds into ``result``.

        Parameters
        ----------
        start
            OMPL start state (read only; it may be the same object as ``result``).
        control
            OMPL control: the nominal physical input.
        duration
            Duration [s].
        result
            OMPL state written with the final state.
        """
        self.calls += 1
        q0: FloatArray | None = None
        try:
            q0 = self._read_state(start)
            w = self._read_control(control)
            q = self.propagate(q0, w, duration)
            self._write_state(q, result)
        except Exception as e:  # noqa: BLE001 - nothing may escape into OMPL
            self._recover(e, q0, start, result)

    def propagate(self, q0: FloatArray, w_nom: FloatArray, duration: float) -> FloatArray:
        """The numpy core of :meth:`__call__`: final state from ``q0`` under ``w_nom``.

        Parameters
        ----------
        q0
            Start state, shape ``(n,)``, assumed safe.
        w_nom
            Nominal physical input, shape ``(m,)``.
        duration
            Duration [s].

        Returns
        -------
        numpy.ndarray
            Final state ``(n,)``: the last safe state in CBF mode.

        Raises
        ------
        ParameterError
            If an argument is non-finite. (:meth:`__call__` catches it.)
        """
        d = float(duration)
        if not (math.isfinite(d) and np.isfinite(q0).all() and np.isfinite(w_nom).all()):
            raise ParameterError("start/control/duration", (q0.tolist(), w_nom.tolist(), d), "must be finite")
        q = q0[None, :]
        w = w_nom[None, :]
        steering = self.steering
        if steering is None:
            self.steps += 1
            return self._integrate(q, w, d)[0]  # type: ignore[no-any-return]
        n = math.ceil(d / self.dt - _STEP_SLACK)
        if n < 1:
            return q0
        h = d / n
        if h > self._max_step:  # rounding left h a hair above dt
            n += 1
            h = d / n
        # Looked up per call (one attribute read), not cached at
        # construction, so that a wrapped or patched safe_step takes effect.
        safe_step = steering.safe_step
        to_control = self._input_to_control
        for _ in range(n):
            self.steps += 1
            q_next, _, status = safe_step(q, to_control(q, w), h)
            self.qp_solves += steering.last_qp_solves
            if status[0] != _RUNNING:
                self.refused_steps += 1
                break
            q = q_next
        return q[0]  # type: ignore[no-any-return]

    def _recover(self, error: Exception, q0: FloatArray | None, start: Any, result: Any) -> None:
        self.errors += 1
        kind = type(error).__qualname__
        if kind not in self._logged:
            # Once per kind: an error that repeats on every call would
            # otherwise flood the log 1e4 times per solve.
            self._logged.add(kind)
            log.error(
                "state propagation failed (%s: %s); the motion is dropped (result = start). "
                "Further %s errors are only counted.",
                kind,
                error,
                kind,
                exc_info=error,
            )
        try:
            if q0 is not None:
                self._write_state(q0, result)
            elif self.state_space is not None:
                self.state_space.copyState(result, start)
        except Exception as e2:  # noqa: BLE001
            if "recover" not in self._logged:
                self._logged.add("recover")
                log.error("could not write the start state into the result either: %s", e2)
