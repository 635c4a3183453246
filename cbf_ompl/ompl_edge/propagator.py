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

**Moving scenes (space-time).** On an ``ob.SpaceTimeStateSpace`` (the
control setup of a moving scene, :func:`~cbf_ompl.ompl_edge.setups.make_control_setup`)
the propagator reads the start's time :math:`t_0` and writes the result at
:math:`t_0 + d`, ``d`` the duration; each CBF sub-step is filtered and gated
at its own start time (``safe_step(q, u, h, t0 + k h)``). The *refused-step
rule*: in a static scene a refused sub-step leaves the robot standing, which
is safe, so the motion stops there and is a valid (shorter) motion. In a
moving scene standing still is not safe by construction (an obstacle may
drive into the robot), so a motion with a refused sub-step does not cover its
duration: its result is written at time ``+inf`` (:data:`REFUSED_TIME`),
outside every horizon, which the setup's validity checker rejects
(:class:`~cbf_ompl.ompl_edge.spacetime_checks.SpaceTimeValidityChecker`: times
outside ``[0, horizon]`` are invalid). So ``si.propagateWhileValid`` (what
``oc.RRT`` and ``oc.PathControl::check`` call) stops before that step and
never keeps it. A negative duration (the filter cannot run backwards) and an
internal error are treated the same way in a moving scene. The plain
propagator integrates exactly and advances the time; whether its states are
free at their times is the validity checker's business, and the motion
between two propagation steps is not checked (as on a static scene, where
the plain propagator's segments are the checker's business too: a stock
baseline).

The propagator never raises into OMPL. An exception that escaped a Python
callback would abort ``ompl.tools.Benchmark`` (which only catches C++
``std::runtime_error``), so every exception is caught, logged once per
exception type, counted in :attr:`CbfQpPropagator.errors`, and the start
state is written into ``result`` (OMPL sees a motion that does not move;
in a moving scene at time ``+inf``, an invalid state, see above).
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
from .spacetime import StateReader, is_space_time, write_state

__all__ = [
    "CbfQpPropagator",
    "REFUSED_TIME",
]

log = logging.getLogger(__name__)

# Slack in the sub-step count: a duration that is a whole multiple of dt up
# to rounding (e.g. 3 * 0.05 = 0.15000000000000002) must not get an extra
# sub-step.
_STEP_SLACK = 1e-9
# safe_step accepts steps up to dt * (1 + 1e-12); stay safely inside that.
_DT_TOLERANCE = 1e-12
_RUNNING = int(SteerStatus.RUNNING)

#: The time [s] written into the result of a motion that does not cover its
#: duration in a moving scene (a refused sub-step, a negative duration, an
#: error): outside every horizon, so the validity checker rejects the state.
REFUSED_TIME = math.inf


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
        cannot be read. An ``ob.SpaceTimeStateSpace`` (required for a moving
        scene) makes the propagator advance time (the module docstring).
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
        the motion stopped at the last safe state (in a moving scene its
        result is invalid: the refused-step rule, module docstring).
    space_time
        Whether the states are space-time states (a moving scene).
    errors
        Calls that raised internally (start written into ``result``).

    Raises
    ------
    ParameterError
        For a settings value out of range, settings that do not suit the
        robot (:math:`\alpha_1 \Delta t > 1` for a relative-degree-1 robot),
        or ``state_space`` / ``si`` do not fit the robot and the scene
        (a moving scene without a space-time state space among them).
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
        self.space_time = state_space is not None and is_space_time(state_space)
        if scene.is_moving and not self.space_time:
            raise ParameterError(
                "state_space", None,
                "a moving scene's propagator needs its ob.SpaceTimeStateSpace (state_space= or si=; "
                "make_control_setup builds it)",
            )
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
        # Space-time states are read through copies of one's own (StateReader's docstring).
        self._reader = StateReader(state_space, 1) if self.space_time else None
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
        if self._reader is not None:
            self._call_timed(start, control, duration, result)
            return
        q0: FloatArray | None = None
        try:
            q0 = self._read_state(start)
            w = self._read_control(control)
            q = self.propagate(q0, w, duration)
            self._write_state(q, result)
        except Exception as e:  # noqa: BLE001 - nothing may escape into OMPL
            self._recover(e, q0, start, result)

    def _call_timed(self, start: Any, control: Any, duration: float, result: Any) -> None:
        """:meth:`__call__` on space-time states: the result at ``t0 + duration`` or at :data:`REFUSED_TIME`."""
        q0: FloatArray | None = None
        try:
            q0, t0 = self._reader.read(self.robot, start)  # type: ignore[union-attr]
            w = self._read_control(control)
            q, t = self.propagate_at(q0, w, duration, t0)
            write_state(self.robot, q, t, result)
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
            If an argument is non-finite (:meth:`__call__` catches it), or
            on ``t0`` for a space-time propagator (use :meth:`propagate_at`).
        """
        if self.space_time:
            raise ParameterError("t0", None, "a space-time propagator's motions have a start time: use propagate_at")
        return self._run(q0, w_nom, duration, None)[0]

    def propagate_at(self, q0: FloatArray, w_nom: FloatArray, duration: float, t0: float) -> tuple[FloatArray, float]:
        """:meth:`propagate` from time ``t0`` [s] in a moving scene: ``(final state, its time)``.

        The time is ``t0 + duration`` when the motion covers its duration
        (every CBF sub-step accepted, each filtered and gated at its own start
        time), else :data:`REFUSED_TIME` (the refused-step rule of the module
        docstring; the state is then the last safe one). The plain
        propagator integrates exactly and always advances the time.

        Raises
        ------
        ParameterError
            If an argument is non-finite. (:meth:`__call__` catches it.)
        """
        t = float(t0)
        if not math.isfinite(t):
            raise ParameterError("t0", t, "must be finite")
        q, covered = self._run(q0, w_nom, duration, t)
        d = float(duration)
        if not covered or (self.steering is not None and d < 0.0):
            return q, REFUSED_TIME
        return q, t + d

    def _run(self, q0: FloatArray, w_nom: FloatArray, duration: float, t0: float | None) -> tuple[FloatArray, bool]:
        """``(final state, whether every sub-step was accepted)``; ``t0`` None: a static scene's call."""
        d = float(duration)
        if not (math.isfinite(d) and np.isfinite(q0).all() and np.isfinite(w_nom).all()):
            raise ParameterError("start/control/duration", (q0.tolist(), w_nom.tolist(), d), "must be finite")
        q = q0[None, :]
        w = w_nom[None, :]
        steering = self.steering
        if steering is None:
            self.steps += 1
            return self._integrate(q, w, d)[0], True
        n = math.ceil(d / self.dt - _STEP_SLACK)
        if n < 1:
            return q0, True
        h = d / n
        if h > self._max_step:  # rounding left h a hair above dt
            n += 1
            h = d / n
        # Looked up per call (one attribute read), not cached at
        # construction, so that a wrapped or patched safe_step takes effect.
        safe_step = steering.safe_step
        to_control = self._input_to_control
        for k in range(n):
            self.steps += 1
            if t0 is None:
                q_next, _, status = safe_step(q, to_control(q, w), h)
            else:
                # Each sub-step filtered and gated at its own start time.
                q_next, _, status = safe_step(q, to_control(q, w), h, t0 + k * h)
            self.qp_solves += steering.last_qp_solves
            if status[0] != _RUNNING:
                self.refused_steps += 1
                return q[0], False
            q = q_next
        return q[0], True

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
            if self.space_time and q0 is not None:
                # Not a motion that covers its duration: invalid (the refused-step rule).
                write_state(self.robot, q0, REFUSED_TIME, result)
            elif self.space_time:
                self.state_space.copyState(result, start)
                result[1].position = REFUSED_TIME
            elif q0 is not None:
                self._write_state(q0, result)
            elif self.state_space is not None:
                self.state_space.copyState(result, start)
        except Exception as e2:  # noqa: BLE001
            if "recover" not in self._logged:
                self._logged.add("recover")
                log.error("could not write the start state into the result either: %s", e2)
