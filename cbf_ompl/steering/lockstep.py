r"""The lockstep integrator both steerings share, with the safety gate.

:class:`LockstepSteering` integrates many (start, target) pairs at once: a
controller gives each running row its QP solution, every step goes
through the safety gate, and :class:`_LockstepRun` keeps the padded output
arrays and the compact working state of the rows still running.
:class:`~cbf_ompl.steering.ExploratorySteering` and
:class:`~cbf_ompl.steering.ExactSteering` supply the controllers; when the
native core implements the robot, the barriers and the backend, they run
there instead (:attr:`LockstepSteering.core`) and this module only packs
the core's arrays.

**Safety gate (discrete time).** The CBF conditions are continuous-time
conditions; applied with a zero-order hold over :math:`\Delta t` they do not
by themselves guarantee :math:`h \ge 0` at the next sample. Every step is
therefore *verified* before it is accepted: the straight segment between the
current and the next reference point must satisfy every barrier (computed
exactly, see :meth:`cbf_ompl.geometry.barriers.Barrier.segment_minimum`, which includes
both end points), the robot's actual motion over the step (an arc, a
parabola) must stay admissible too, checked through a convexity bound over
the tube of radius :meth:`~cbf_ompl.robots.Robot.chord_deviation` around
the chord (:meth:`cbf_ompl.geometry.barriers.Barrier.tube_lower_bound`), and the
robot's internal limits must hold at the next state. A rejected step is retried with the physical input halved, up to
``max_backtracks`` times; if none passes, the trajectory ends at its last
(verified) state with status :attr:`SteerStatus.UNSAFE_STEP`. An infeasible
QP likewise ends the trajectory (:attr:`SteerStatus.INFEASIBLE`). So every
returned state, every straight segment between consecutive states and the
motion actually driven between them satisfy the barriers by construction,
with no tolerance.

Everything here works for any workspace dimension :math:`D` (the robot's
``workspace_dim``): states, reference points and barriers are arrays whose
last axis is the robot's.

**In time (moving obstacles).** Given a
:class:`~cbf_ompl.geometry.barriers.timed_set.TimedBarrierSet` with moving
columns, every lane carries its time: lane ``i`` starts at ``t0[i]``
(default 0) and its state ``k`` is at the sequential sum
``((t0 + d_0) + d_1) + ...`` of the step durations before it, the rule the
core and the planner share. The rows get :math:`\partial h / \partial t`
(:mod:`cbf_ompl.steering.cbf_qp`), and the gate checks each step
:math:`(p_0, t) \to (p_1, t + \Delta t)` with
:meth:`~cbf_ompl.geometry.barriers.timed_set.TimedBarrierSet.segment_check_at`:
static columns as above, moving ones on the chord relative to the
obstacle, split at the motion's knots, with the robot's *time-matched*
chord deviation (:meth:`~cbf_ompl.robots.Robot.timed_chord_deviation`).
Such a set runs on the numpy reference (``core`` is None). A set with no
moving column is its static stack: everything is bit for bit the static
steering, and the times are ignored.

For the single integrator the gate never fires when
:math:`\alpha_1 \Delta t \le 1`: the barriers are convex and the dynamics
linear, so :math:`h(p + u\Delta t) \ge (1 - \alpha_1\Delta t) h(p)` along the
whole segment. For the unicycle's arcs and the double integrator's parabolas
the margin between the continuous condition and the sampled one is small
and the gate fires rarely, near obstacles at grazing incidence.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..geometry.barriers import BarrierSet, GradientTerms
from ..geometry.barriers.timed_set import TimedBarrierSet
from ..exceptions import ParameterError
from ..native.steering import native_core
from ..robots import Robot
from ..robots.base import FloatArray
from .cbf_qp import CbfQpFilter
from .result import SteeringResult, SteerStatus
from .settings import SettingsView, SteeringSettings

__all__ = [
    "LockstepSteering",
]

# controller(k, rows, q_rows, h_rows, grad_rows, t_rows) -> (u, found, used_qp per row); grad_rows
# are the barrier gradients at the rows' positions (shared with the gate's tube bound), t_rows
# the rows' times.
Controller = Callable[
    [int, NDArray[np.int64], FloatArray, FloatArray, GradientTerms, FloatArray],
    tuple[FloatArray, NDArray[np.bool_], NDArray[np.bool_]],
]
# finished(k, rows, q_rows) -> status codes (RUNNING where it goes on)
Finisher = Callable[[int, NDArray[np.int64], FloatArray], NDArray[np.int8]]

# Plain ints: comparing an array with an IntEnum member converts it every time.
_RUNNING, _INFEASIBLE, _UNSAFE = int(SteerStatus.RUNNING), int(SteerStatus.INFEASIBLE), int(SteerStatus.UNSAFE_STEP)


class LockstepSteering(SettingsView):
    """Shared lockstep integrator with the safety gate (the base of both steerings).

    Parameters
    ----------
    robot, barriers
        Dynamics and stacked barriers: a
        :class:`~cbf_ompl.geometry.barriers.BarrierSet`, or a
        :class:`~cbf_ompl.geometry.barriers.timed_set.TimedBarrierSet`
        (moving obstacles; one without moving columns is its static stack).
    settings
        :class:`~cbf_ompl.steering.SteeringSettings` (default: the defaults with the robot's gains),
        checked for the robot (:meth:`~cbf_ompl.steering.SteeringSettings.check_for`).
    native
        Run on the native core when it implements the robot, the barriers
        and the backend (:mod:`cbf_ompl.native.steering`; default True);
        False keeps the numpy reference path, which is the specification.
        Moving barriers always run on the reference path.
    **overrides
        Fields of ``settings`` to replace (``dt=0.1``, ``gains=...``; see
        :meth:`~cbf_ompl.steering.SteeringSettings.build`).
    """

    def __init__(
        self,
        robot: Robot,
        barriers: BarrierSet | TimedBarrierSet,
        settings: SteeringSettings | None = None,
        *,
        native: bool = True,
        **overrides: Any,
    ) -> None:
        self.robot = robot
        if isinstance(barriers, TimedBarrierSet) and not barriers.is_moving:
            barriers = barriers.static
        #: The moving barriers (None: static; ``barriers`` is then a plain BarrierSet).
        self.timed: TimedBarrierSet | None = barriers if isinstance(barriers, TimedBarrierSet) else None
        self.barriers = barriers
        #: The :class:`~cbf_ompl.steering.SteeringSettings` in use.
        self.settings = SteeringSettings.build(settings, robot=robot, **overrides).check_for(robot)
        #: QPs the last :meth:`safe_step` call needed (closed form or backend,
        #: see :class:`~cbf_ompl.steering.Trajectory`).
        self.last_qp_solves = 0
        self.filter = CbfQpFilter(robot, barriers, self.settings)
        if not isinstance(native, bool):
            raise ParameterError("native", native, "must be True or False")
        s = self.settings
        #: The native core's steering object (:func:`cbf_ompl.native.steering.native_core`),
        #: or None: a user robot or barrier, a backend the core does not embed, or ``native=False``.
        self.core = (
            native_core(
                robot,
                barriers,
                backend=s.backend,
                dt=s.dt,
                alpha1=s.gains.alpha1,
                alpha2=s.gains.alpha2,
                margin=s.margin,
                clf_rate=s.clf_rate,
                slack_weight=s.slack_weight,
                max_backtracks=s.max_backtracks,
            )
            if native and self.timed is None
            else None
        )

    # ------------------------------------------------------- barriers in time

    def barrier_values(self, p: FloatArray, t: FloatArray | float | None) -> FloatArray:
        """Barrier values ``(N, K)`` at positions ``p`` and times ``t`` (ignored when nothing moves)."""
        if self.timed is None:
            return self.barriers.compute_barrier(p)
        return self.timed.compute_barrier_at(p, 0.0 if t is None else t)

    def barrier_minimum(self, p: FloatArray, t: FloatArray | float | None) -> FloatArray:
        """Smallest barrier value ``(N,)`` at ``(p, t)`` (``+inf`` with no barriers)."""
        if self.timed is None:
            return self.barriers.min_value(p)
        return self.timed.min_value_at(p, 0.0 if t is None else t)

    def barrier_gradients(self, p: FloatArray, t: FloatArray | float | None) -> GradientTerms:
        """:meth:`~cbf_ompl.geometry.barriers.BarrierSet.gradient_terms` at ``(p, t)``."""
        if self.timed is None:
            return self.barriers.gradient_terms(p)
        return self.timed.gradient_terms_at(p, 0.0 if t is None else t)

    def start_times(self, t0: Any, n: int) -> FloatArray:
        """The lanes' start times ``(n,)`` from a scalar or per-lane ``t0``.

        Raises
        ------
        ParameterError
            On ``t0`` of the wrong shape or non-finite.
        """
        arr = np.asarray(t0, dtype=float) if not isinstance(t0, (str, bytes)) else np.array(np.nan)
        out = np.full(n, float(arr)) if arr.ndim == 0 else arr.reshape(-1).copy()
        if out.shape != (n,) or not np.all(np.isfinite(out)):
            raise ParameterError("t0", t0, f"must be a finite time [s] or ({n},) of them, one per lane")
        return out

    def _packed(self, arrays: tuple[FloatArray, ...], targets: FloatArray) -> SteeringResult:
        """A result from the core's padded arrays; ``min_barrier`` and ``error`` evaluated on first access."""
        robot, barriers = self.robot, self.barriers
        states, inputs, durations, count, status, arc, qps = arrays
        # Evaluated from a private copy of the states and from _check_pairs'
        # private copy of the targets, so whatever the caller does to the
        # result's arrays or to its own targets first, the values are the ones
        # an eager evaluation would have given.
        own = states.copy()

        def evaluate() -> tuple[FloatArray, FloatArray]:
            N, L, n = own.shape
            ends = own[np.arange(N), count - 1]
            # Over every barrier (the core skips the ones culled for a run);
            # padding repeats the last state, so it does not change the minimum.
            h = barriers.min_value(robot.position(own.reshape(N * L, n))).reshape(N, L)
            return h.min(axis=1), robot.target_error(ends, targets)

        return SteeringResult._deferred(
            evaluate,
            states=states,
            inputs=inputs,
            durations=durations,
            num_states=count,
            status=status,
            arc_length=arc,
            qp_solves=qps,
        )

    def _check_pairs(self, starts: FloatArray, targets: FloatArray) -> tuple[FloatArray, FloatArray]:
        n = self.robot.state_dim
        s = np.array(starts, dtype=float, ndmin=2)
        t = np.array(targets, dtype=float, ndmin=2)
        if s.ndim != 2 or s.shape[1] != n:
            raise ParameterError("starts", s.shape, f"must have shape (N, {n}) for robot {self.robot.name}")
        if t.shape != s.shape:
            raise ParameterError("targets", t.shape, f"must have the shape of starts {s.shape}")
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(t))):
            raise ParameterError("starts/targets", "non-finite", "must be finite")
        return s, t

    def _gate(
        self,
        q: FloatArray,
        q_new: FloatArray,
        h0: FloatArray,
        w: FloatArray,
        dt: float | FloatArray,
        grad0: GradientTerms | None = None,
        t0: FloatArray | None = None,
    ) -> tuple[NDArray[np.bool_], FloatArray]:
        """Whether each step ``q -> q_new`` under ``w`` is admissible, and the barrier values at ``q_new``.

        ``grad0``: the barrier gradients at ``q``'s positions, if known
        (see :meth:`~cbf_ompl.geometry.barriers.BarrierSet.segment_check`).
        ``t0``: the steps' start times (moving barriers; they end at ``t0 + dt``).
        """
        robot = self.robot
        deviation = robot.chord_deviation(q, w, dt)
        if self.timed is None:
            ok, h1 = self.barriers.segment_check(robot.position(q), robot.position(q_new), h0, deviation, grad0)
        else:
            start = np.zeros(len(q)) if t0 is None else t0
            ok, h1 = self.timed.segment_check_at(
                robot.position(q), start, robot.position(q_new), start + dt, h0,
                deviation, robot.timed_chord_deviation(q, w, dt), grad0,
            )
        ok &= robot.state_limits_ok(q_new)
        return ok, h1

    def _safe_step(
        self,
        q: FloatArray,
        w: FloatArray,
        h0: FloatArray,
        dt: float | None = None,
        grad: GradientTerms | None = None,
        t0: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray]:
        step = self.dt if dt is None else dt
        q_new = self.robot.integrate(q, w, step)
        ok, h1 = self._gate(q, q_new, h0, w, step, grad, t0)
        for _ in range(self.max_backtracks):
            if ok.all():
                break
            bad = np.flatnonzero(~ok)
            w[bad] *= 0.5
            q_new[bad] = self.robot.integrate(q[bad], w[bad], step)
            sub = None if grad is None else grad.rows(bad)
            t_bad = None if t0 is None else t0[bad]
            ok[bad], h1[bad] = self._gate(q[bad], q_new[bad], h0[bad], w[bad], step, sub, t_bad)
        return q_new, w, ok, h1

    def safe_step(
        self, q: FloatArray, u_ref: FloatArray, dt: float | None = None, t0: Any = 0.0
    ) -> tuple[FloatArray, FloatArray, NDArray[np.int8]]:
        """One filtered, gated step of the CBF-QP for a batch.

        Parameters
        ----------
        q
            States ``(N, n)``, each assumed safe.
        u_ref
            Reference QP variables ``(N, m)``.
        dt
            Step [s]; at most the filter's ``dt`` (default: that ``dt``).
        t0
            The states' time [s] (scalar or ``(N,)``; read when obstacles move).

        Returns
        -------
        q_next, w, status
            Next states (the current state where the step was refused), the
            physical inputs applied (zero where refused), and per row
            :attr:`SteerStatus.RUNNING` (accepted), :attr:`SteerStatus.INFEASIBLE`
            or :attr:`SteerStatus.UNSAFE_STEP`. The number of QPs the call
            needed is left in ``last_qp_solves``.
        """
        h = self.dt if dt is None else float(dt)
        if not 0.0 < h <= self.dt * (1.0 + 1e-12):
            raise ParameterError("dt", dt, f"must be in (0, {self.dt}]")
        q = np.array(q, dtype=float, ndmin=2)
        u_arr = np.array(u_ref, dtype=float, ndmin=2)
        times = self.start_times(t0, len(q))
        core = self.core
        if core is not None:
            q_next, w_out = np.empty_like(q), np.empty((len(q), self.robot.control_dim))
            codes = np.empty(len(q), dtype=np.int8)
            total = 0
            for i in range(len(q)):
                q_next[i], w_out[i], codes[i], nqp = core.safe_step(q[i], np.ascontiguousarray(u_arr[i]), h, float(times[i]))
                total += nqp
            self.last_qp_solves = total
            return q_next, w_out, codes
        h0 = self.barrier_values(self.robot.position(q), times)
        res = self.filter.filter(q, u_arr, h0, None, times)
        q_next = q.copy()
        w_out = np.zeros((len(q), self.robot.control_dim))
        status = np.full(len(q), SteerStatus.INFEASIBLE, dtype=np.int8)
        rows = np.flatnonzero(res.found)
        if len(rows):
            w = np.clip(self.robot.control_to_input(q[rows], res.u[rows]), self.robot.input_low, self.robot.input_high)
            qn, w, ok, _ = self._safe_step(q[rows], w, h0[rows], h, None, times[rows])
            acc = rows[ok]
            q_next[acc] = qn[ok]
            w_out[acc] = w[ok]
            status[acc] = SteerStatus.RUNNING
            status[rows[~ok]] = SteerStatus.UNSAFE_STEP
        self.last_qp_solves = res.qp_solves
        return q_next, w_out, status

    def _run(
        self,
        starts: FloatArray,
        targets: FloatArray,
        max_steps: int,
        controller: Controller,
        finished: Finisher,
        initial_status: NDArray[np.int8] | None = None,
        stop: Callable[[], bool] | None = None,
        t0: FloatArray | None = None,
    ) -> SteeringResult:
        """Integrate every row for at most ``max_steps`` steps under ``controller`` until ``finished`` ends it.

        ``t0``: the rows' start times ``(N,)`` (default 0).
        """
        run = _LockstepRun(self, starts, max_steps, initial_status, t0)
        for k in range(max_steps):
            if not len(run.act):
                break
            if stop is not None and stop():
                run.status[run.act] = SteerStatus.INTERRUPTED
                break
            run.step(k, controller, finished)
            run.compact()
        return run.result(targets)


class _LockstepRun:
    """One lockstep integration: the padded output arrays and the running rows' working state.

    The working state is compact: ``act`` (the running rows' indices) and
    ``qa``, ``ha``, ``arc_a``, ``min_a``, ``qps_a`` shrink only when rows end
    (:meth:`compact`), so a step of an unchanged set does no gathering or
    scattering of it. Every running row has taken exactly ``k`` steps at
    step ``k``, so its next state goes to column ``k + 1``.
    """

    def __init__(
        self,
        steering: LockstepSteering,
        starts: FloatArray,
        max_steps: int,
        initial_status: NDArray[np.int8] | None,
        t0: FloatArray | None = None,
    ) -> None:
        self.steering = steering
        robot = steering.robot
        N, n, m = len(starts), robot.state_dim, robot.control_dim
        L = max_steps + 1
        self.states = np.empty((N, L, n))
        self.states[:, 0] = starts
        self.inputs = np.zeros((N, L - 1, m))
        self.durations = np.zeros((N, L - 1))
        self.count = np.ones(N, dtype=np.int64)
        self.status = np.zeros(N, dtype=np.int8) if initial_status is None else initial_status.astype(np.int8)
        self.arc = np.zeros(N)
        self.qps = np.zeros(N, dtype=np.int64)
        #: Each row's time: its start time plus its durations so far, summed in order.
        self.t = np.zeros(N) if t0 is None else np.array(t0, dtype=float)
        h_start = steering.barrier_values(robot.position(starts), self.t)
        self.has_barriers = h_start.shape[1] > 0
        self.min_b = h_start.min(axis=1) if self.has_barriers else np.full(N, np.inf)
        self.q = starts.copy()
        self.act = np.flatnonzero(self.status == _RUNNING)
        self.qa, self.ha, self.ta = self.q[self.act], h_start[self.act], self.t[self.act]
        self.arc_a, self.min_a, self.qps_a = self.arc[self.act], self.min_b[self.act], self.qps[self.act]
        self.everyone = len(self.act) == N

    def step(self, k: int, controller: Controller, finished: Finisher) -> None:
        """Step ``k`` of every running row: controller, input box, gated step; refused rows get their status."""
        steering = self.steering
        robot = steering.robot
        act, qa, ha, ta = self.act, self.qa, self.ha, self.ta
        grad = steering.barrier_gradients(robot.position(qa), ta)
        u, found, used = controller(k, act, qa, ha, grad, ta)
        self.qps_a += used
        # ``pos``: where the rows still in play sit in the working arrays (None: all of them).
        pos: NDArray[np.int64] | None = None
        q0, h0, g0, u0, t0 = qa, ha, grad, u, ta
        if not found.all():
            self.status[act[~found]] = _INFEASIBLE
            pos = np.flatnonzero(found)
            q0, h0, u0, t0 = qa[pos], ha[pos], u[pos], ta[pos]
            g0 = grad.rows(pos)
        if not len(q0):
            return
        # np.clip's dispatch costs more than the two ufuncs it stands for.
        w = np.minimum(np.maximum(robot.control_to_input(q0, u0), robot.input_low), robot.input_high)
        q_new, w, ok, h_new = steering._safe_step(q0, w, h0, None, g0, t0)
        if not ok.all():
            self.status[(act if pos is None else act[pos])[~ok]] = _UNSAFE
            oi = np.flatnonzero(ok)
            pos = oi if pos is None else pos[oi]
            q0, q_new, w, h_new = q0[oi], q_new[oi], w[oi], h_new[oi]
        rows = act if pos is None else act[pos]
        if len(rows):
            self._record(k, rows, pos, q0, q_new, w, h_new, finished)

    def _record(
        self,
        k: int,
        rows: NDArray[np.int64],
        pos: NDArray[np.int64] | None,
        q0: FloatArray,
        q_new: FloatArray,
        w: FloatArray,
        h_new: FloatArray,
        finished: Finisher,
    ) -> None:
        """Store the accepted steps ``q0 -> q_new`` of ``rows`` and ask ``finished`` which of them end."""
        robot, dt = self.steering.robot, self.steering.dt
        if self.everyone and pos is None:
            self.states[:, k + 1] = q_new
            self.inputs[:, k] = w
            self.durations[:, k] = dt
        else:
            self.states[rows, k + 1] = q_new
            self.inputs[rows, k] = w
            self.durations[rows, k] = dt
        self.count[rows] = k + 2
        d_pos = robot.position(q_new) - robot.position(q0)
        # |d| summed over the D components in index order (the core's order).
        sq = d_pos[:, 0] ** 2
        for a in range(1, d_pos.shape[1]):
            sq = sq + d_pos[:, a] ** 2
        step_arc = np.sqrt(sq)
        st = finished(k, rows, q_new)
        ended = st != _RUNNING
        if ended.any():
            self.status[rows[ended]] = st[ended]
        if pos is None:
            # The working state is the new one, row for row.
            self.arc_a += step_arc
            self.ta = self.ta + dt
            if self.has_barriers:
                np.minimum(self.min_a, h_new.min(axis=1), out=self.min_a)
            self.qa, self.ha = q_new, h_new
        else:
            # Rows refused this step keep their state (they retire in compact).
            self.arc_a[pos] += step_arc
            self.ta[pos] = self.ta[pos] + dt
            if self.has_barriers:
                self.min_a[pos] = np.minimum(self.min_a[pos], h_new.min(axis=1))
            self.qa[pos] = q_new
            self.ha[pos] = h_new

    def _retire(self, keep: NDArray[np.bool_] | None) -> None:
        """Write the working state of the rows not in ``keep`` (all if None) back to the full arrays."""
        out = self.act if keep is None else self.act[~keep]
        sel = slice(None) if keep is None else ~keep
        self.q[out], self.arc[out], self.t[out] = self.qa[sel], self.arc_a[sel], self.ta[sel]
        self.min_b[out], self.qps[out] = self.min_a[sel], self.qps_a[sel]

    def compact(self) -> None:
        """Retire the rows that ended and shrink the working state to the running ones."""
        keep = self.status[self.act] == _RUNNING
        if keep.all():
            return
        self._retire(keep)
        self.act, self.qa, self.ha, self.ta = self.act[keep], self.qa[keep], self.ha[keep], self.ta[keep]
        self.arc_a, self.min_a, self.qps_a = self.arc_a[keep], self.min_a[keep], self.qps_a[keep]
        self.everyone = False

    def result(self, targets: FloatArray) -> SteeringResult:
        """The batch, each row padded past its end with its last state (so ``end_states`` is a plain gather)."""
        if len(self.act):
            self._retire(None)
        count = self.count
        idx = np.minimum(np.arange(self.states.shape[1])[None, :], (count - 1)[:, None])
        states = np.take_along_axis(self.states, idx[:, :, None], axis=1)
        error = self.steering.robot.target_error(self.q, targets)
        return SteeringResult(
            states, self.inputs, self.durations, count, self.status, self.arc, self.min_b, self.qps, error
        )
