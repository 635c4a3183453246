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

**Moving scenes (space-time control setups).** The path is the setup's
propagator's *replay* of the controls from the start at t = 0: state
``j + 1`` is ``si.propagate(state j, control j, 1 step)``, so its time is
``t_j + dt`` (the propagator's rule, result time = start time + duration),
``duration_j == t_{j+1} - t_j`` to rounding, and ``oc.PathControl::check``,
which replays the same calls, reproduces every state exactly. The replay
stops before the first step that is not valid (the refused-step rule of
:mod:`cbf_ompl.ompl_edge.propagator`). Its states are the tree's wherever
the tree's input meets the CBF-QP's rows at the path's time, which can fail
in two cases, where the replay follows the filter instead (safe by the
gate, possibly a little off the tree's state):

* a fractional step (driftless robots, the end of a terminal-connection
  piece) becomes a full step at the scaled input as above: the same curve,
  driven slower, so it ends ``dt - tau`` later than in the tree, and every
  later state of the path is that much later than its tree time;
* a rewire re-times a subtree (the native core re-verifies its edges with
  the gate at the new times, but their inputs were QP answers at the old
  times; the rows at the new times can refuse them).

The double integrator has no fractional steps: its paths keep the tree's
times exactly. The planner reports a path only if it satisfies the goal and
replays (:meth:`~cbf_ompl.planning.tree_planner.TreePlannerBase._checked_path`);
:func:`control_times` gives its times.

Why not keep the tree's times: ``oc.PathControl::check`` replays
``floor(0.5 + d / dt)`` full propagation steps of ``dt`` for a duration ``d``,
so a duration that is not a whole number of steps cannot replay at its own
times; the tree's times are on the ``dt`` grid only where the steering made
no fractional step (changing that is the native core's terminal connection).
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import CbfOmplError, ParameterError
from ..robots import Robot
from .spacetime import StateReader, is_space_time, state_time, write_state

__all__ = [
    "STEP_SLACK",
    "TIME_TOLERANCE",
    "build_control_path",
    "check_control_duration",
    "control_steps",
    "control_times",
    "first_unreplayed_state",
    "replay_error",
]

FloatArray = NDArray[np.float64]

log = logging.getLogger(__name__)

#: Largest difference [s] between a replayed and a recorded state's time that
#: :func:`first_unreplayed_state` accepts (both are sums of the same steps in floats).
TIME_TOLERANCE = 1e-9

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
    if is_space_time(si.getStateSpace()):
        return _replayed_path(si, robot, path, q[0], w, dt)
    robot.state_to_ompl(q[0], scratch)
    path.append(scratch)
    for j in range(len(w)):
        robot.state_to_ompl(q[j + 1], scratch)
        robot.control_to_ompl(w[j], control)
        path.append(scratch, control, dt)
    return path


def _replayed_path(si: Any, robot: Robot, path: Any, q0: FloatArray, controls: FloatArray, dt: float) -> Any:
    """A moving scene's control path: the setup's propagator's replay of ``controls`` from ``(q0, 0)``.

    Each state is ``si.propagate`` of the one before for one step (so its
    time is the previous time plus ``dt``, the propagator's rule). The
    replay stops before the first step whose result is not valid (a refused
    sub-step is written at time ``+inf``: the refused-step rule), so such a
    path ends short of the goal and the planner does not report it as exact.
    """
    cur, nxt = si.allocState(), si.allocState()
    control = si.allocControl()
    write_state(robot, q0, 0.0, cur)
    path.append(cur)
    for j in range(len(controls)):
        robot.control_to_ompl(controls[j], control)
        si.propagate(cur, control, 1, nxt)
        if not si.isValid(nxt):
            log.debug("control path replay: step %d of %d is not valid; the path ends before it", j, len(controls))
            break
        path.append(nxt, control, dt)
        cur, nxt = nxt, cur
    return path


def control_times(si: Any, path: Any) -> FloatArray:
    """The time component [s] of every state of a control path in a space-time setup.

    Read through a scratch copy (:class:`~cbf_ompl.ompl_edge.spacetime.StateReader`).

    Raises
    ------
    ParameterError
        On ``"state_space"`` when ``si``'s space is not space-time.
    """
    space = si.getStateSpace()
    if not is_space_time(space):
        raise ParameterError("state_space", type(space).__name__, "has no time component (not a moving scene's setup)")
    reader = StateReader(space)
    return np.array([state_time(reader(path.getState(i))) for i in range(path.getStateCount())], dtype=float)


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
    if is_space_time(si.getStateSpace()):
        reader = StateReader(si.getStateSpace(), 2)

        def read(state: Any, k: int) -> FloatArray:
            return robot.state_from_ompl(reader(state, k)[0])
    else:

        def read(state: Any, k: int) -> FloatArray:
            return robot.state_from_ompl(state)

    for i in range(path.getControlCount()):
        k = int(math.floor(0.5 + path.getControlDuration(i) / step))
        si.propagate(path.getState(i), path.getControl(i), k, nxt)
        d = float(si.distance(nxt, path.getState(i + 1)))
        diff = read(nxt, 0) - read(path.getState(i + 1), 1)
        for a in robot.angle_indices:
            diff[a] = (diff[a] + math.pi) % (2.0 * math.pi) - math.pi
        worst_d = max(worst_d, d)
        worst_c = max(worst_c, float(np.abs(diff).max()))
        failures += d > tol
    return worst_d, worst_c, failures


def first_unreplayed_state(si: Any, path: Any) -> int:
    """The first state of a control path that ``oc.PathControl::check`` would not accept; the state count if none.

    ``check``'s test, control by control (``src/ompl/control/src/PathControl.cpp``):
    state ``i`` is valid, ``floor(0.5 + duration_i / step)`` propagation
    steps from it are all valid (``si.propagateWhileValid``) and end within
    float epsilon of state ``i + 1`` in the space's distance. In space-time
    also the replay's time must be state ``i + 1``'s (within
    :data:`TIME_TOLERANCE`): OMPL's distance with time weight 0 ignores a
    time difference, so ``check`` alone would pass a path at wrong times
    (DEVELOPERS.md, "Control setups on moving scenes"). A failure at control
    ``i`` returns ``i + 1`` (the states before it replay); a one-state path
    returns 0 when that state is invalid.
    """
    n = int(path.getStateCount())
    if n == 0:
        return 0
    step = float(si.getPropagationStepSize())
    tol = float(np.finfo(np.float32).eps)
    nxt = si.allocState()
    if not si.isValid(path.getState(0)):
        return 0
    reader = StateReader(si.getStateSpace(), 2) if is_space_time(si.getStateSpace()) else None
    for i in range(int(path.getControlCount())):
        k = int(math.floor(0.5 + path.getControlDuration(i) / step))
        if int(si.propagateWhileValid(path.getState(i), path.getControl(i), k, nxt)) != k:
            return i + 1
        if not float(si.distance(nxt, path.getState(i + 1))) <= tol:
            return i + 1
        if reader is not None:
            gap = state_time(reader(nxt, 0)) - state_time(reader(path.getState(i + 1), 1))
            if not abs(gap) <= TIME_TOLERANCE:
                return i + 1
    return n
