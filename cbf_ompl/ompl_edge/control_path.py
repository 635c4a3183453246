r"""Dense trajectories as OMPL control paths that OMPL can replay.

OMPL 2.0.1's ``oc.PathControl::check`` (``src/ompl/control/src/PathControl.cpp``)
takes, for every control ``i``, ``steps = floor(0.5 + duration_i / step)``
propagation steps from state ``i`` with ``si.propagateWhileValid`` and
requires all of them to be valid and the result to be within
``std::numeric_limits<float>::epsilon()`` (1.19e-7) of state ``i + 1`` in the
space's distance. It does not look at the ``[min, max]`` control duration;
planners and ``Benchmark``'s ``correct solution`` rely on ``check``. The
setup's propagator (:class:`~cbf_ompl.ompl_edge.propagator.CbfQpPropagator`)
is called once per propagation step with the step size as duration, treats
the control as the *nominal* input and applies the CBF-QP-filtered input
closest to it, through the safety gate.

:func:`control_steps` turns the planner's dense trajectory (one physical
input and one duration per integration step) into controls that replay:

* **One control per propagation step.** Every step of the trajectory is a
  whole number of propagation steps ``dt`` (``duration / dt`` an integer up
  to rounding) or a fractional one (shorter than ``dt``). A step of ``k``
  whole steps becomes ``k`` controls of duration ``dt`` with the same input,
  the intermediate states integrated exactly (zero-order hold composes:
  holding ``w`` for ``k dt`` is holding it ``k`` times for ``dt``); so every
  duration is ``dt``, within any ``[min, max]`` range with ``min <= 1 <= max``.
* **A fractional step of a driftless robot is a full step at a scaled
  input.** Let :math:`\dot x = g(x) w` (no drift, time-invariant, ``g``
  locally Lipschitz) and let :math:`x(t)` hold ``w`` from ``x(0) = x_0`` for
  :math:`t \in [0, \tau]`, :math:`0 < \tau < \Delta t`. With
  :math:`s = \tau / \Delta t \in (0, 1)` put :math:`y(t) = x(s t)` for
  :math:`t \in [0, \Delta t]`. Then :math:`\dot y(t) = s\,\dot x(s t) = g(y(t))\,(s w)`
  and :math:`y(0) = x_0`, so by uniqueness :math:`y` is *the* solution for
  the constant input :math:`s w` held for :math:`\Delta t`, and
  :math:`y(\Delta t) = x(\tau)`: the same end state, along the same curve
  (a reparametrisation), so the safety gate's verdict on the step (chord,
  tube, end state) is the same. :math:`s w` is admissible: the input box
  contains 0 and is convex (:math:`v_{min} \le 0 \le v_{max}`,
  :math:`\omega_{min} < 0 < \omega_{max}`, :math:`|w_i| \le v_{max}`), so it
  contains :math:`s w` with :math:`w`. It also meets the CBF-QP's rows
  whenever :math:`w` does: every row is :math:`a^\top u \le b` with
  :math:`u` linear in :math:`w` and :math:`b \ge 0` for the first-order robots
  (``alpha1 * max(h - margin, min(h, 1e-13))`` with :math:`h` above the
  strict floor, the input bounds), so :math:`a^\top (s u) = s\,a^\top u \le
  \max(0, b) = b`. The filter therefore returns :math:`s w` unchanged and the
  replay reproduces the state.
* **Robots with drift** (the double integrator) get no such identity: a
  fractional step is not a full step at any constant input in general (the
  velocity needs :math:`a' = a\tau/\Delta t`, the position
  :math:`a' = (v\tau + a\tau^2/2 - v\Delta t)\,2/\Delta t^2`). Their
  steering produces only whole steps instead: QP steps are ``dt`` and the
  terminal connection's pieces are whole multiples of ``dt``
  (:meth:`~cbf_ompl.robots.DoubleIntegrator.terminal_connection`); a
  fractional step there is a :class:`~cbf_ompl.exceptions.CbfOmplError`.

Why a replay reproduces the states: every input of the trajectory was
applied through the same gate and meets the CBF-QP's rows at its state
(QP answers to the tolerance ``1e-7``, terminal-connection steps by their
own check, :func:`cbf_ompl.steering.exact.rows_admit`), so the filter
returns it (to rounding) and the gate accepts it again. What is left is
rounding: measured replay differences stay below ``1e-12`` on the three
robots (``tests/test_control_paths.py`` allows ``1e-9``). This needs the
planner's ``time_step`` to be the propagation step size (the defaults): with
another, steps are split or rescaled and the filter runs at states the
planner never filtered at; :func:`build_control_path` logs a warning then.
Steps the gate refused and retried with a halved input keep that input;
for the first-order robots it meets the rows too (they hold at 0). For the
double integrator, whose HOCBF rows can exclude 0, such a step can replay
differently; :func:`replay_error` measures it.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import CbfOmplError, ParameterError
from ..robots import Robot

__all__ = [
    "STEP_SLACK",
    "build_control_path",
    "check_control_duration",
    "control_steps",
    "replay_error",
]

FloatArray = NDArray[np.float64]

log = logging.getLogger(__name__)

#: Relative slack in ``duration / dt`` under which a duration counts as a whole
#: number of steps (``3 * 0.05`` is ``0.15000000000000002``).
STEP_SLACK = 1e-9


def control_steps(
    robot: Robot, states: FloatArray, inputs: FloatArray, durations: FloatArray, dt: float
) -> tuple[FloatArray, FloatArray]:
    """The dense trajectory as whole propagation steps of ``dt``: ``(states, controls)``.

    Parameters
    ----------
    robot
        The robot (its ``driftless`` flag decides whether fractional steps may be rescaled).
    states, inputs, durations
        ``(K + 1, n)``, ``(K, m)`` and ``(K,)``: the planner's dense
        trajectory (physical inputs held for the durations).
    dt
        The propagation step size [s].

    Returns
    -------
    states, controls
        ``(J + 1, n)`` states (the first is ``states[0]``, every recorded
        state is kept, whole multi-step durations add their intermediate
        states) and ``(J, m)`` physical inputs, each held for exactly ``dt``.

    Raises
    ------
    CbfOmplError
        For a fractional step of a robot with drift, or a non-positive duration.
    """
    if not (math.isfinite(dt) and dt > 0.0):
        raise ParameterError("propagation step size", dt, "must be positive and finite")
    out_states = [np.asarray(states[0], dtype=float)]
    out_controls: list[FloatArray] = []
    for k in range(len(durations)):
        d = float(durations[k])
        w = np.asarray(inputs[k], dtype=float)
        if not d > 0.0:
            raise CbfOmplError(f"step {k} of the trajectory has duration {d!r}; OMPL control paths need d > 0")
        whole = round(d / dt)
        if whole >= 1 and abs(d - whole * dt) <= STEP_SLACK * d:
            q = out_states[-1]
            for _ in range(whole - 1):
                q = robot.integrate(q[None, :], w[None, :], dt)[0]
                out_states.append(q)
                out_controls.append(w)
            out_states.append(np.asarray(states[k + 1], dtype=float))
            out_controls.append(w)
            continue
        if d > dt:
            raise CbfOmplError(
                f"step {k} of the trajectory lasts {d!r} s, not a whole number of propagation steps of {dt!r} s"
            )
        if not robot.driftless:
            raise CbfOmplError(
                f"step {k} of the trajectory lasts {d!r} s < the propagation step {dt!r} s; the {robot.name} "
                "has drift, so it is not a full step at a scaled input"
            )
        out_states.append(np.asarray(states[k + 1], dtype=float))
        out_controls.append(w * (d / dt))
    controls = np.array(out_controls, dtype=float).reshape(-1, robot.control_dim)
    return np.array(out_states), controls


def check_control_duration(si: Any) -> None:
    """Refuse a control setup whose ``[min, max]`` control duration excludes one propagation step.

    Every control of the planner's paths is held for one step; the planner
    calls this at the start of ``solve``, before planning.

    Raises
    ------
    ParameterError
        On field ``"control duration"`` (value ``(min, max)`` in steps).
    """
    lo, hi = int(si.getMinControlDuration()), int(si.getMaxControlDuration())
    if not lo <= 1 <= hi:
        raise ParameterError(
            "control duration", (lo, hi),
            "CBF-RRT* holds each input for one propagation step; "
            "use si.setMinMaxControlDuration(1, max) with max >= 1",
        )


def build_control_path(
    si: Any,
    robot: Robot,
    states: FloatArray,
    inputs: FloatArray,
    durations: FloatArray,
    time_step: float | None = None,
) -> Any:
    """An ``oc.PathControl`` of the dense trajectory whose controls OMPL replays (see the module docstring).

    ``time_step`` is the planner's integration step, if known: a warning is
    logged when it is not the setup's propagation step size.

    Raises
    ------
    ParameterError
        On field ``"control duration"`` when the setup's ``[min, max]``
        control duration excludes one propagation step.
    CbfOmplError
        As :func:`control_steps`.
    """
    from ompl import control as oc

    check_control_duration(si)
    dt = float(si.getPropagationStepSize())
    if time_step is not None and abs(float(time_step) - dt) > STEP_SLACK * dt:
        log.warning(
            "planner time_step %g s differs from the setup's propagation step %g s: the control path's "
            "replay through the CBF-QP propagator may differ from the planned motion", time_step, dt,
        )
    q, w = control_steps(robot, states, inputs, durations, dt)
    path = oc.PathControl(si)
    scratch = si.allocState()
    control = si.allocControl()
    robot.state_to_ompl(q[0], scratch)
    path.append(scratch)
    for j in range(len(w)):
        robot.state_to_ompl(q[j + 1], scratch)
        robot.control_to_ompl(w[j], control)
        path.append(scratch, control, dt)
    return path


def replay_error(si: Any, robot: Robot, path: Any) -> tuple[float, float, int]:
    """Replay a control path with ``si.propagate``: ``(worst OMPL distance, worst component, failures)``.

    Each control is propagated from its recorded state for
    ``floor(0.5 + duration / step)`` steps, as ``PathControl::check`` does;
    the worst ``si.distance`` to the recorded next state, the worst absolute
    difference of any state component (angles wrapped) and the number of
    controls whose distance exceeds ``PathControl::check``'s tolerance
    (``float`` epsilon). A diagnostic for tests and users.
    """
    step = float(si.getPropagationStepSize())
    nxt = si.allocState()
    worst_d = worst_c = 0.0
    failures = 0
    tol = float(np.finfo(np.float32).eps)
    for i in range(path.getControlCount()):
        k = int(math.floor(0.5 + path.getControlDuration(i) / step))
        si.propagate(path.getState(i), path.getControl(i), k, nxt)
        d = float(si.distance(nxt, path.getState(i + 1)))
        diff = robot.state_from_ompl(nxt) - robot.state_from_ompl(path.getState(i + 1))
        for a in robot.angle_indices:
            diff[a] = (diff[a] + math.pi) % (2.0 * math.pi) - math.pi
        worst_d = max(worst_d, d)
        worst_c = max(worst_c, float(np.abs(diff).max()))
        failures += d > tol
    return worst_d, worst_c, failures
