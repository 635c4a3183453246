r"""Safe steering: the paper's exploratory and exact local motion planners.

Both planners integrate the robot under a QP safety filter, many
(start, target) pairs in lockstep:

- :class:`ExploratorySteering` (``ExpLPlanning``) tracks the open-loop
  control :math:`u_{OL}` towards a target through the CBF-QP for the
  open-loop horizon; the trajectory ends wherever it ends, safely.
- :class:`ExactSteering` (``ExtLPlanning``) runs the CLF-CBF-QP towards a
  target with a step budget; it succeeds only if it ends within a tolerance
  of the target.

**Safety gate (discrete time).** The CBF conditions are continuous-time
conditions; applied with a zero-order hold over :math:`\Delta t` they do not
by themselves guarantee :math:`h \ge 0` at the next sample. Every step is
therefore *verified* before it is accepted: the straight segment between the
current and the next reference point must satisfy every barrier (computed
exactly, see :meth:`cbf_ompl.barriers.Barrier.segment_minimum`, which includes
both end points), the robot's actual motion over the step (an arc, a
parabola) must stay admissible too, checked through a convexity bound over
the tube of radius :meth:`~cbf_ompl.robots.Robot.chord_deviation` around
the chord (:meth:`cbf_ompl.barriers.Barrier.tube_lower_bound`), and the
robot's internal limits must hold at the next state. A rejected step is retried with the physical input halved, up to
``max_backtracks`` times; if none passes, the trajectory ends at its last
(verified) state with status :attr:`SteerStatus.UNSAFE_STEP`. An infeasible
QP likewise ends the trajectory (:attr:`SteerStatus.INFEASIBLE`). So every
returned state, every straight segment between consecutive states and the
motion actually driven between them satisfy the barriers by construction,
with no tolerance.

For the single integrator the gate never fires when
:math:`\alpha_1 \Delta t \le 1`: the barriers are convex and the dynamics
linear, so :math:`h(p + u\Delta t) \ge (1 - \alpha_1\Delta t) h(p)` along the
whole segment. For the unicycle's arcs and the double integrator's parabolas
the margin between the continuous condition and the sampled one is small
and the gate fires rarely, near obstacles at grazing incidence.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..barriers import BarrierSet, GradientTerms
from .cbf_qp import CbfQpFilter, ClassKGains
from ..exceptions import ParameterError
from ..native.steering import native_core
from ..robots import Robot
from ..robots.base import FloatArray, check_positive
from .result import SteerStatus

__all__ = [
    "ExactSteering",
    "ExploratorySteering",
    "SteerStatus",
    "SteeringResult",
    "Trajectory",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Trajectory:
    """One steered trajectory.

    Attributes
    ----------
    states
        ``(L, n)`` states, the start first.
    inputs
        ``(L - 1, m)`` physical inputs; ``inputs[k]`` is held for ``durations[k]``
        seconds from ``states[k]`` and yields ``states[k + 1]``.
    durations
        ``(L - 1,)`` step durations [s].
    status
        How it ended.
    arc_length
        Length of the reference point's polyline [m].
    min_barrier
        Smallest barrier value over all states (``inf`` with no barriers).
    qp_solves
        Steps that needed the QP: the unconstrained (or CLF-only) minimiser
        broke a row. Solved by the closed-form box optimum when that meets
        every row, else by the backend (or the native core's dense solver).
    error
        Final distance to the target (robot's :meth:`~cbf_ompl.robots.Robot.target_error`).
    """

    states: FloatArray
    inputs: FloatArray
    durations: FloatArray
    status: SteerStatus
    arc_length: float
    min_barrier: float
    qp_solves: int
    error: float

    @property
    def end(self) -> FloatArray:
        """Final state, ``(n,)``."""
        return self.states[-1]

    @property
    def num_steps(self) -> int:
        """Number of integration steps (``len(states) - 1``)."""
        return len(self.durations)

    @property
    def duration(self) -> float:
        """Total duration [s]."""
        return float(self.durations.sum())


@dataclass(frozen=True)
class SteeringResult:
    """A batch of steered trajectories, padded to a common length.

    Attributes
    ----------
    states
        ``(N, L, n)``; row ``i`` is valid up to ``num_states[i]`` (the rest
        repeats the last state).
    inputs, durations
        ``(N, L - 1, m)`` and ``(N, L - 1)``, zero past the end.
    num_states
        ``(N,)`` number of valid states (``>= 1``: the start).
    status
        ``(N,)`` :class:`SteerStatus` codes.
    arc_length, min_barrier, error
        ``(N,)`` floats, see :class:`Trajectory`.
    qp_solves
        ``(N,)`` integers.

    Notes
    -----
    Results of the native core (:attr:`~ExploratorySteering.core`)
    evaluate ``min_barrier`` and ``error`` on first access, with the values
    an eager evaluation gives: from the steered runs themselves and a
    private copy of the targets, so changing the result's arrays or the
    caller's targets first changes nothing. Both are diagnostics (every state
    already passed the safety gate) that the planners never read, and
    evaluating them for every steering call was 16-20% of a planner's CPU
    time (``paper``, 1,500 iterations, ``benchmarks/profile_planner.py
    --no-profile``: CBF-RRT* 1.75-1.79 s eager, 1.34-1.48 s deferred).
    """

    states: FloatArray
    inputs: FloatArray
    durations: FloatArray
    num_states: NDArray[np.int64]
    status: NDArray[np.int8]
    arc_length: FloatArray
    min_barrier: FloatArray
    qp_solves: NDArray[np.int64]
    error: FloatArray

    @classmethod
    def _deferred(cls, evaluate: Callable[[], tuple[FloatArray, FloatArray]], **arrays: FloatArray) -> SteeringResult:
        """A result whose ``min_barrier`` and ``error`` are ``evaluate()``, computed on first access."""
        result = object.__new__(cls)
        for name, value in arrays.items():
            object.__setattr__(result, name, value)
        object.__setattr__(result, "_evaluate", evaluate)
        return result

    def __getattr__(self, name: str) -> FloatArray:
        # Python calls this only for attributes that are not set, so eager
        # results and every other field never come here.
        evaluate = self.__dict__.get("_evaluate")
        if evaluate is None or name not in ("min_barrier", "error"):
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        min_barrier, error = evaluate()
        object.__setattr__(self, "min_barrier", min_barrier)
        object.__setattr__(self, "error", error)
        self.__dict__.pop("_evaluate", None)
        return self.__dict__[name]  # type: ignore[no-any-return]

    def __getstate__(self) -> dict[str, object]:
        # Pickle and copy the values, not the evaluator (a closure over the steering object).
        self.min_barrier  # noqa: B018 - evaluates a deferred result
        return {k: v for k, v in self.__dict__.items() if k != "_evaluate"}

    def __len__(self) -> int:
        return len(self.num_states)

    @property
    def end_states(self) -> FloatArray:
        """Final state of each trajectory, ``(N, n)``."""
        return self.states[np.arange(len(self)), self.num_states - 1]

    @property
    def reached(self) -> NDArray[np.bool_]:
        """Exact steering: which trajectories ended within tolerance."""
        return self.status == SteerStatus.REACHED

    @property
    def total_steps(self) -> int:
        """Integration steps over the whole batch."""
        return int((self.num_states - 1).sum())

    def trajectory(self, i: int) -> Trajectory:
        """Trajectory ``i``, trimmed to its valid part (arrays are copies)."""
        n = int(self.num_states[i])
        return Trajectory(
            states=self.states[i, :n].copy(),
            inputs=self.inputs[i, : n - 1].copy(),
            durations=self.durations[i, : n - 1].copy(),
            status=SteerStatus(int(self.status[i])),
            arc_length=float(self.arc_length[i]),
            min_barrier=float(self.min_barrier[i]),
            qp_solves=int(self.qp_solves[i]),
            error=float(self.error[i]),
        )


# controller(k, rows, q_rows, h_rows, grad_rows) -> (u, found, used_qp per row); grad_rows are
# the barrier gradients at the rows' positions (shared with the gate's tube bound).
_Controller = Callable[
    [int, NDArray[np.int64], FloatArray, FloatArray, GradientTerms],
    tuple[FloatArray, NDArray[np.bool_], NDArray[np.bool_]],
]
# finished(k, rows, q_rows) -> status codes (RUNNING where it goes on)
_Finisher = Callable[[int, NDArray[np.int64], FloatArray], NDArray[np.int8]]


class _LockstepSteering:
    """Shared lockstep integrator with the safety gate."""

    def __init__(
        self,
        robot: Robot,
        barriers: BarrierSet,
        *,
        dt: float = 0.05,
        gains: ClassKGains | None = None,
        backend: str = "daqp",
        margin: float = 0.0,
        max_backtracks: int = 4,
        clf_rate: float = 1.0,
        slack_weight: float = 1e3,
        native: bool = True,
    ) -> None:
        self.robot = robot
        self.barriers = barriers
        self.dt = check_positive("dt", dt)
        self.gains = gains if gains is not None else ClassKGains()
        if robot.relative_degree == 1 and self.gains.alpha1 * self.dt > 1.0:
            raise ParameterError(
                "alpha1", self.gains.alpha1, f"alpha1 * dt must be <= 1 (dt = {self.dt}) for the discrete-time CBF condition"
            )
        if not isinstance(max_backtracks, (int, np.integer)) or isinstance(max_backtracks, bool) or max_backtracks < 0:
            raise ParameterError("max_backtracks", max_backtracks, "must be a non-negative integer")
        self.max_backtracks = int(max_backtracks)
        #: QPs the last :meth:`safe_step` call needed (closed form or backend, see :class:`Trajectory`).
        self.last_qp_solves = 0
        self.filter = CbfQpFilter(
            robot,
            barriers,
            dt=self.dt,
            gains=self.gains,
            backend=backend,
            margin=margin,
            clf_rate=clf_rate,
            slack_weight=slack_weight,
        )
        if not isinstance(native, bool):
            raise ParameterError("native", native, "must be True or False")
        #: The native core's steering object (:func:`cbf_ompl.native.steering.native_core`),
        #: or None: a user robot or barrier, a backend the core does not embed, or ``native=False``.
        self.core = (
            native_core(
                robot,
                barriers,
                backend=backend,
                dt=self.dt,
                alpha1=self.gains.alpha1,
                alpha2=self.gains.alpha2,
                margin=self.filter.margin,
                clf_rate=self.filter.clf_rate,
                slack_weight=self.filter.slack_weight,
                max_backtracks=self.max_backtracks,
            )
            if native
            else None
        )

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
    ) -> tuple[NDArray[np.bool_], FloatArray]:
        """Whether each step ``q -> q_new`` under ``w`` is admissible, and the barrier values at ``q_new``.

        ``grad0``: the barrier gradients at ``q``'s positions, if known
        (see :meth:`~cbf_ompl.barriers.BarrierSet.segment_check`).
        """
        robot = self.robot
        deviation = robot.chord_deviation(q, w, dt)
        ok, h1 = self.barriers.segment_check(robot.position(q), robot.position(q_new), h0, deviation, grad0)
        ok &= robot.state_limits_ok(q_new)
        return ok, h1

    def _safe_step(
        self,
        q: FloatArray,
        w: FloatArray,
        h0: FloatArray,
        dt: float | None = None,
        grad: GradientTerms | None = None,
    ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray]:
        step = self.dt if dt is None else dt
        q_new = self.robot.integrate(q, w, step)
        ok, h1 = self._gate(q, q_new, h0, w, step, grad)
        for _ in range(self.max_backtracks):
            if ok.all():
                break
            bad = np.flatnonzero(~ok)
            w[bad] *= 0.5
            q_new[bad] = self.robot.integrate(q[bad], w[bad], step)
            sub = None if grad is None else GradientTerms(grad.gx[bad], grad.gy[bad], grad.norm[bad])
            ok[bad], h1[bad] = self._gate(q[bad], q_new[bad], h0[bad], w[bad], step, sub)
        return q_new, w, ok, h1

    def safe_step(
        self, q: FloatArray, u_ref: FloatArray, dt: float | None = None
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
        core = self.core
        if core is not None:
            q_next, w_out = np.empty_like(q), np.empty((len(q), self.robot.control_dim))
            codes = np.empty(len(q), dtype=np.int8)
            total = 0
            for i in range(len(q)):
                q_next[i], w_out[i], codes[i], nqp = core.safe_step(q[i], np.ascontiguousarray(u_arr[i]), h)
                total += nqp
            self.last_qp_solves = total
            return q_next, w_out, codes
        h0 = self.barriers.compute_barrier(self.robot.position(q))
        res = self.filter.filter(q, u_arr, h0)
        q_next = q.copy()
        w_out = np.zeros((len(q), self.robot.control_dim))
        status = np.full(len(q), SteerStatus.INFEASIBLE, dtype=np.int8)
        rows = np.flatnonzero(res.found)
        if len(rows):
            w = np.clip(self.robot.control_to_input(q[rows], res.u[rows]), self.robot.input_low, self.robot.input_high)
            qn, w, ok, _ = self._safe_step(q[rows], w, h0[rows], h)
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
        controller: _Controller,
        finished: _Finisher,
        initial_status: NDArray[np.int8] | None = None,
        stop: Callable[[], bool] | None = None,
    ) -> SteeringResult:
        robot, barriers, dt = self.robot, self.barriers, self.dt
        N, n, m = len(starts), robot.state_dim, robot.control_dim
        L = max_steps + 1
        states = np.empty((N, L, n))
        states[:, 0] = starts
        inputs = np.zeros((N, L - 1, m))
        durations = np.zeros((N, L - 1))
        count = np.ones(N, dtype=np.int64)
        status = np.zeros(N, dtype=np.int8) if initial_status is None else initial_status.astype(np.int8)
        arc = np.zeros(N)
        qps = np.zeros(N, dtype=np.int64)
        h_start = barriers.compute_barrier(robot.position(starts))
        has_barriers = h_start.shape[1] > 0
        min_b = h_start.min(axis=1) if has_barriers else np.full(N, np.inf)
        q = starts.copy()
        lo, hi = robot.input_low, robot.input_high
        # Plain ints: comparing an array with an IntEnum member converts it every time.
        running, infeasible, unsafe = int(SteerStatus.RUNNING), int(SteerStatus.INFEASIBLE), int(SteerStatus.UNSAFE_STEP)
        # The running rows' working state, compact: ``act`` (their indices)
        # and these arrays shrink only when rows end, so a step of an
        # unchanged set does no gathering or scattering of the working state.
        # Every running row has taken exactly k steps at step k, so its next
        # state goes to column k + 1.
        act = np.flatnonzero(status == running)
        qa, ha = q[act], h_start[act]
        arc_a, min_a, qps_a = arc[act], min_b[act], qps[act]
        everyone = len(act) == N

        def retire(keep: NDArray[np.bool_] | None) -> None:
            """Write the working state of the rows not in ``keep`` (all if None) back to the full arrays."""
            out = act if keep is None else act[~keep]
            sel = slice(None) if keep is None else ~keep
            q[out], arc[out], min_b[out], qps[out] = qa[sel], arc_a[sel], min_a[sel], qps_a[sel]

        for k in range(max_steps):
            if not len(act):
                break
            if stop is not None and stop():
                status[act] = SteerStatus.INTERRUPTED
                break
            grad = barriers.gradient_terms(robot.position(qa))
            u, found, used = controller(k, act, qa, ha, grad)
            qps_a += used
            # ``pos``: where the rows still in play sit in the working arrays (None: all of them).
            pos: NDArray[np.int64] | None = None
            q0, h0, g0, u0 = qa, ha, grad, u
            if not found.all():
                status[act[~found]] = infeasible
                pos = np.flatnonzero(found)
                q0, h0, u0 = qa[pos], ha[pos], u[pos]
                g0 = GradientTerms(grad.gx[pos], grad.gy[pos], grad.norm[pos])
            if len(q0):
                # np.clip's dispatch costs more than the two ufuncs it stands for.
                w = np.minimum(np.maximum(robot.control_to_input(q0, u0), lo), hi)
                q_new, w, ok, h_new = self._safe_step(q0, w, h0, None, g0)
                if not ok.all():
                    status[(act if pos is None else act[pos])[~ok]] = unsafe
                    oi = np.flatnonzero(ok)
                    pos = oi if pos is None else pos[oi]
                    q0, q_new, w, h_new = q0[oi], q_new[oi], w[oi], h_new[oi]
                rows = act if pos is None else act[pos]
                if len(rows):
                    if everyone and pos is None:
                        states[:, k + 1] = q_new
                        inputs[:, k] = w
                        durations[:, k] = dt
                    else:
                        states[rows, k + 1] = q_new
                        inputs[rows, k] = w
                        durations[rows, k] = dt
                    count[rows] = k + 2
                    d_pos = robot.position(q_new) - robot.position(q0)
                    step_arc = np.sqrt(d_pos[:, 0] ** 2 + d_pos[:, 1] ** 2)
                    st = finished(k, rows, q_new)
                    ended = st != running
                    if ended.any():
                        status[rows[ended]] = st[ended]
                    if pos is None:
                        # The working state is the new one, row for row.
                        arc_a += step_arc
                        if has_barriers:
                            np.minimum(min_a, h_new.min(axis=1), out=min_a)
                        qa, ha = q_new, h_new
                    else:
                        # Rows refused this step keep their state (they retire below).
                        arc_a[pos] += step_arc
                        if has_barriers:
                            min_a[pos] = np.minimum(min_a[pos], h_new.min(axis=1))
                        qa[pos] = q_new
                        ha[pos] = h_new
            keep = status[act] == running
            if not keep.all():
                retire(keep)
                act, qa, ha = act[keep], qa[keep], ha[keep]
                arc_a, min_a, qps_a = arc_a[keep], min_a[keep], qps_a[keep]
                everyone = False
        if len(act):
            retire(None)
        # Pad past each end with the last state so end_states is a plain gather.
        idx = np.minimum(np.arange(L)[None, :], (count - 1)[:, None])
        states = np.take_along_axis(states, idx[:, :, None], axis=1)
        error = robot.target_error(q, targets)
        return SteeringResult(states, inputs, durations, count, status, arc, min_b, qps, error)


class ExploratorySteering(_LockstepSteering):
    r"""Exploratory local planner (``ExpLPlanning``): track :math:`u_{OL}` through the CBF-QP.

    For each pair, the robot's open-loop plan (:meth:`~cbf_ompl.robots.Robot.open_loop`)
    gives :math:`u_{OL}(k)` for its horizon; each step solves the CBF-QP
    :math:`\min \|u - u_{OL}(k)\|^2` subject to the HOCBF and input rows and
    applies the result (through the safety gate). The trajectory ends after
    the horizon, or earlier at its last safe state when the QP is infeasible
    or no step passes the gate.

    Parameters
    ----------
    robot, barriers
        Dynamics and stacked barriers.
    dt
        Integration step [s]; suggested range ``[0.01, 0.2]``, default 0.05.
    gains
        HOCBF class-K gains (default :math:`\alpha_1 = \alpha_2 = 1`).
    backend
        QP backend name, default ``"daqp"``.
    margin
        Barrier margin (rows keep :math:`h \ge` margin), default 0.
    max_backtracks
        Input halvings tried when a step fails the safety gate, default 4.
    max_steps
        Cap on the horizon in steps (default 1000).
    native
        Run on the native core when it implements the robot, the barriers
        and the backend (:mod:`cbf_ompl.native.steering`; default True);
        False keeps the numpy reference path, which is the specification.
    """

    def __init__(self, robot: Robot, barriers: BarrierSet, *, max_steps: int = 1000, **kwargs: object) -> None:
        super().__init__(robot, barriers, **kwargs)  # type: ignore[arg-type]
        if not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ParameterError("max_steps", max_steps, "must be a positive integer")
        self.max_steps = int(max_steps)

    def steer(
        self, starts: FloatArray, targets: FloatArray, stop: Callable[[], bool] | None = None
    ) -> SteeringResult:
        """Steer every ``starts[i]`` towards ``targets[i]``, all in lockstep.

        ``stop`` (e.g. an OMPL ``PlannerTerminationCondition``) is polled before
        every integration step; when it returns True the trajectories still
        running end where they are with :attr:`SteerStatus.INTERRUPTED`.
        """
        starts, targets = self._check_pairs(starts, targets)
        if self.core is not None:
            return self._packed(self.core.explore(starts, targets, self.max_steps, stop), targets)
        plan = self.robot.open_loop(starts, targets, self.dt)
        horizon = np.minimum(plan.steps, self.max_steps)

        def controller(
            k: int, rows: NDArray[np.int64], qa: FloatArray, ha: FloatArray, grad: GradientTerms
        ) -> tuple[FloatArray, NDArray[np.bool_], NDArray[np.bool_]]:
            res = self.filter.filter(qa, plan.control(k, rows), ha, grad)
            return res.u, res.found, res.used_qp

        # Status codes as int8 arrays once (numpy converts an IntEnum per call).
        codes = np.array([SteerStatus.RUNNING, SteerStatus.COMPLETED], dtype=np.int8)

        def finished(k: int, rows: NDArray[np.int64], qn: FloatArray) -> NDArray[np.int8]:
            return codes[(k + 1 >= horizon[rows]).view(np.int8)]

        return self._run(starts, targets, int(horizon.max()), controller, finished, stop=stop)


class ExactSteering(_LockstepSteering):
    r"""Exact local planner (``ExtLPlanning``): the CLF-CBF-QP towards a target.

    Each step solves :math:`\min \|u - u_{nom}\|^2 + w_\delta\delta^2` subject to
    :math:`L_f V + L_g V u + c_3 V \le \delta` and the HOCBF and input rows,
    with the robot's CLF (:meth:`~cbf_ompl.robots.Robot.clf`; :math:`u_{nom} = 0`
    as in the paper for the single integrator and the unicycle, the plan's
    acceleration for the double integrator's tracking CLF). The trajectory
    succeeds (:attr:`SteerStatus.REACHED`) when the robot's target error is
    at most ``tolerance``; it fails when the budget ``max_steps`` (the paper's
    :math:`T`) runs out, when the error has not decreased by 0.1% for
    ``stall_steps`` steps, or when the QP or the gate stops it.

    Parameters
    ----------
    robot, barriers, dt, gains, backend, margin, max_backtracks
        As for :class:`ExploratorySteering`.
    max_steps
        Step budget :math:`T`; suggested range ``[10, 2000]``, default 300.
    tolerance
        Success radius on the target error (m; for the double integrator the
        norm of the position and velocity errors); suggested ``[1e-3, 0.5]``,
        default 0.02.
    clf_rate
        :math:`c_3`; default 1 (the paper's value). Suggested ``(0, 10]``.
    slack_weight
        :math:`w_\delta`; default 1e3 (see :class:`~cbf_ompl.cbf_qp.CbfQpFilter`).
    stall_steps
        Steps without 0.1% improvement after which the attempt is abandoned,
        default 40.
    progress_window
        :math:`W`; once the plan has ended, an attempt is also abandoned
        (STALLED) as soon as, at the rate its error fell over the last
        :math:`W` steps, it could not get within ``tolerance`` before the
        budget runs out:
        :math:`(e_{k-W} - e_k)(T - 1 - k) < W (e_k - \text{tolerance})`.
        A linear extrapolation overestimates how fast an exponentially
        converging error gets there, so it stops attempts that creep (e.g.
        sliding along an obstacle), not ones that converge. In planner runs
        on the ``paper`` scene, attempts that used up the whole budget took
        about a quarter of all exact-steering steps before. 0 turns it off;
        default 20.
    connect
        If True (default), a trajectory that gets within ``tolerance`` is
        completed by the robot's exact terminal connection
        (:meth:`~cbf_ompl.robots.Robot.terminal_connection`: a straight step
        for the single integrator, turn-drive-turn for the unicycle, a
        two-step dead-beat for the double integrator), every piece checked
        by the safety gate, and its last state is then *exactly* the target.
        This keeps a rewired vertex's state, so its children's edges stay
        attached; without it the tree would hold gaps of up to ``tolerance``.
        A connection that is not admissible gives
        :attr:`SteerStatus.CONNECTION_FAILED`.
    connect_on_stall
        If True (default) and ``connect`` is on, a trajectory that STALLED
        (a local minimum of the CLF-CBF-QP: e.g. a unicycle with
        ``v_min = 0`` whose target is straight behind it gets ``u = 0``) also
        tries the terminal connection from where it stopped; if that is
        admissible (every piece through the gate) it ends exactly at the
        target as REACHED, otherwise it stays STALLED.
    reference
        What the CLF-CBF-QP's cost :math:`\|u - u_{ref}\|^2 + w_\delta \delta^2`
        stays close to, for robots whose CLF has a static equilibrium
        (unicycle, single integrator; the double integrator's CLF tracks the
        plan either way). ``"zero"`` (default): :math:`u_{ref} = 0`, the
        paper's exact local planner (§III); the min-norm CLF control then
        has speed :math:`c_3 V / \|L_g V\|`, which decays with the error,
        so the last metre is covered exponentially. ``"plan"``: the
        open-loop plan :math:`u_{OL}` while it runs, then the first control
        of a fresh plan from the current state
        (:meth:`~cbf_ompl.robots.Robot.tail_reference`), so the robot keeps
        the plan's speed until it arrives; the CLF row still certifies
        progress. Not the paper's setting; offered for speed.
    """

    def __init__(
        self,
        robot: Robot,
        barriers: BarrierSet,
        *,
        max_steps: int = 300,
        tolerance: float = 0.02,
        stall_steps: int = 40,
        progress_window: int = 20,
        connect: bool = True,
        connect_on_stall: bool = True,
        reference: str = "zero",
        **kwargs: object,
    ) -> None:
        super().__init__(robot, barriers, **kwargs)  # type: ignore[arg-type]
        if reference not in ("zero", "plan"):
            raise ParameterError("reference", reference, "must be 'zero' or 'plan'")
        self.reference = reference
        # "plan" only changes robots whose CLF ignores the reference.
        self._track_plan = reference == "plan" and not robot.clf_tracks_reference
        if not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ParameterError("max_steps", max_steps, "must be a positive integer")
        if not isinstance(stall_steps, (int, np.integer)) or stall_steps < 1:
            raise ParameterError("stall_steps", stall_steps, "must be a positive integer")
        self.max_steps = int(max_steps)
        self.tolerance = check_positive("tolerance", tolerance)
        self.stall_steps = int(stall_steps)
        if not isinstance(progress_window, (int, np.integer)) or isinstance(progress_window, bool) or progress_window < 0:
            raise ParameterError("progress_window", progress_window, "must be a non-negative integer")
        self.progress_window = int(progress_window)
        self.connect = bool(connect)
        self.connect_on_stall = bool(connect_on_stall)

    def steer(
        self,
        starts: FloatArray,
        targets: FloatArray,
        stop: Callable[[], bool] | None = None,
        *,
        cost_offsets: FloatArray | None = None,
        cost_bounds: FloatArray | None = None,
        shared_bound: bool = False,
    ) -> SteeringResult:
        """Steer every ``starts[i]`` to ``targets[i]`` exactly (within tolerance), in lockstep.

        Parameters
        ----------
        starts, targets
            ``(N, n)`` pairs.
        stop
            As for :meth:`ExploratorySteering.steer`.
        cost_offsets, cost_bounds
            Optional ``(N,)`` arrays: a row is only of use to the caller if
            ``cost_offsets[i] + arc_length[i] < cost_bounds[i]`` (e.g. a tree
            vertex's cost-to-come plus the edge against the best cost so far).
            A row is abandoned (:attr:`SteerStatus.PRUNED`) as soon as its arc
            length plus the straight-line distance left to the target
            position makes that impossible; the answer to the caller's
            question is unchanged, only time is saved. Honoured by the
            native core (rows run one by one, in the given order); the
            lockstep reference path ignores them.
        shared_bound
            The rows compete for one bound (choose-parent): once a row is
            REACHED with total ``cost_offsets[i] + arc_length[i]``, later rows
            must beat that instead.
        """
        starts, targets = self._check_pairs(starts, targets)
        robot, dt = self.robot, self.dt
        N = len(starts)
        if self.core is not None:
            offsets = np.zeros(N) if cost_offsets is None else np.asarray(cost_offsets, dtype=float)
            bounds = np.full(N, np.inf) if cost_bounds is None else np.asarray(cost_bounds, dtype=float)
            if offsets.shape != (N,) or bounds.shape != (N,):
                raise ParameterError("cost_offsets/cost_bounds", (offsets.shape, bounds.shape), f"must have shape ({N},)")
            arrays = self.core.exact(
                starts,
                targets,
                self.max_steps,
                self.tolerance,
                self.stall_steps,
                self.progress_window,
                self.connect,
                self.connect_on_stall,
                self._track_plan,
                np.ascontiguousarray(offsets),
                np.ascontiguousarray(bounds),
                bool(shared_bound),
                stop,
            )
            return self._packed(arrays, targets)
        plan = robot.open_loop(starts, targets, dt)
        # The reference rollout of the plan (free-space dynamics), then the
        # target; only robots whose CLF tracks it need it.
        K = int(min(plan.steps.max(), self.max_steps)) if robot.clf_tracks_reference else 0
        ref = np.empty((N, K + 1, robot.state_dim))
        ref[:, 0] = starts
        x = starts.copy()
        for k in range(K):
            live = k < plan.steps
            u = plan.control(k)
            x_next = robot.integrate(x, robot.control_to_input(x, u), dt)
            x = np.where(live[:, None], x_next, targets)
            ref[:, k + 1] = x
        best = robot.target_error(starts, targets)
        last_gain = np.zeros(N, dtype=np.int64)
        done_at_start = best <= self.tolerance

        def controller(
            k: int, rows: NDArray[np.int64], qa: FloatArray, ha: FloatArray, grad: GradientTerms
        ) -> tuple[FloatArray, NDArray[np.bool_], NDArray[np.bool_]]:
            kk = min(k, K)
            live = k < plan.steps[rows]
            # Once a row's plan has ended its reference is the target itself
            # (not the rolled-out end of the plan, which differs by rounding),
            # so a row steers the same alone as in any batch.
            q_ref = np.where(live[:, None], ref[rows, kk], targets[rows])
            u_ref = np.where(live[:, None], plan.control(k, rows), 0.0)
            V, lf_v, lg_v, u_nom = robot.clf(qa, targets[rows], q_ref, u_ref)
            if self._track_plan:
                u_nom = u_ref
                if not live.all():
                    # The fresh plan only for rows whose own plan has ended.
                    tail = robot.tail_reference(qa, targets[rows], dt)
                    u_nom = np.where(live[:, None], u_ref, 0.0 if tail is None else tail)
            res = self.filter.filter_clf(qa, u_nom, V, lf_v, lg_v, ha, grad)
            return res.u, res.found, res.used_qp

        W = self.progress_window
        err_hist = np.zeros((N, self.max_steps)) if W else None

        def finished(k: int, rows: NDArray[np.int64], qn: FloatArray) -> NDArray[np.int8]:
            err = robot.target_error(qn, targets[rows])
            improved = err < best[rows] * (1.0 - 1e-3)
            best[rows] = np.minimum(best[rows], err)
            last_gain[rows] = np.where(improved, k, last_gain[rows])
            out = np.full(len(rows), SteerStatus.RUNNING, dtype=np.int8)
            past_plan = k >= plan.steps[rows]
            out[past_plan & (k - last_gain[rows] >= self.stall_steps)] = SteerStatus.STALLED
            if err_hist is not None:
                err_hist[rows, k] = err
                if k >= W:
                    gain = err_hist[rows, k - W] - err
                    slow = gain * (self.max_steps - 1 - k) < W * (err - self.tolerance)
                    out[past_plan & slow] = SteerStatus.STALLED
            out[k + 1 >= self.max_steps] = SteerStatus.BUDGET_EXHAUSTED
            out[err <= self.tolerance] = SteerStatus.REACHED
            return out

        initial = np.where(done_at_start, SteerStatus.REACHED, SteerStatus.RUNNING).astype(np.int8)
        result = self._run(starts, targets, self.max_steps, controller, finished, initial, stop)
        return self._connect(result, targets) if self.connect else result

    def _connection_states(self, q: FloatArray, target: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """States, inputs and durations of the exact connection ``q -> target``, or None."""
        robot = self.robot
        pieces = robot.terminal_connection(q, target)
        if pieces is None:
            return None
        lo, hi = robot.input_low, robot.input_high
        states = [q]
        for j, (w, tau) in enumerate(pieces):
            if not (np.all(w >= lo) and np.all(w <= hi) and tau > 0.0):
                return None
            nxt = robot.integrate(states[-1][None, :], w[None, :], tau)[0]
            if j == len(pieces) - 1:
                # Snap rounding away so the end is bit-identical to the target;
                # the gate below checks the snapped segment.
                diff = nxt - target
                for a in robot.angle_indices:
                    diff[a] = np.mod(diff[a] + np.pi, 2.0 * np.pi) - np.pi
                if np.abs(diff).max() > 1e-6:
                    return None
                nxt = target.copy()
            states.append(nxt)
        st = np.array(states)
        if len(st) > 1:
            h0 = self.barriers.compute_barrier(robot.position(st[:-1]))
            w_all = np.array([w for w, _ in pieces]).reshape(-1, robot.control_dim)
            taus = np.array([tau for _, tau in pieces], dtype=float)
            if not self._gate(st[:-1], st[1:], h0, w_all, taus)[0].all():
                return None
        w_arr = np.array([w for w, _ in pieces]).reshape(-1, robot.control_dim)
        return st[1:], w_arr, np.array([tau for _, tau in pieces], dtype=float)

    def _connect(self, result: SteeringResult, targets: FloatArray) -> SteeringResult:
        reached = result.status == SteerStatus.REACHED
        stalled = (result.status == SteerStatus.STALLED) if self.connect_on_stall else np.zeros_like(reached)
        rows = np.flatnonzero(reached | stalled)
        if not len(rows):
            return result
        extra: dict[int, tuple[FloatArray, FloatArray, FloatArray]] = {}
        status = result.status.copy()
        for i in rows:
            conn = self._connection_states(result.end_states[i], targets[i])
            if conn is None:
                if reached[i]:
                    status[i] = SteerStatus.CONNECTION_FAILED
                continue
            status[i] = SteerStatus.REACHED
            if len(conn[0]):
                extra[int(i)] = conn
        width = max((len(c[0]) for c in extra.values()), default=0)
        N, L, n = result.states.shape
        states = np.concatenate([result.states, np.repeat(result.states[:, -1:], width, axis=1)], axis=1)
        inputs = np.concatenate([result.inputs, np.zeros((N, width, result.inputs.shape[2]))], axis=1)
        durations = np.concatenate([result.durations, np.zeros((N, width))], axis=1)
        count = result.num_states.copy()
        arc = result.arc_length.copy()
        min_b = result.min_barrier.copy()
        error = result.error.copy()
        pos = self.robot.position
        for i, (st, w, tau) in extra.items():
            c, k = int(count[i]), len(st)
            prev = states[i, c - 1]
            states[i, c : c + k] = st
            states[i, c + k :] = st[-1]
            inputs[i, c - 1 : c - 1 + k] = w
            durations[i, c - 1 : c - 1 + k] = tau
            count[i] = c + k
            chain = np.vstack([prev[None, :], st])
            arc[i] += float(np.linalg.norm(np.diff(pos(chain), axis=0), axis=1).sum())
            min_b[i] = min(min_b[i], float(self.barriers.min_value(pos(st)).min()))
            error[i] = 0.0
        for i in rows:
            if status[i] == SteerStatus.REACHED and int(i) not in extra:
                error[i] = float(self.robot.target_error(result.end_states[i : i + 1], targets[i : i + 1])[0])
        return SteeringResult(states, inputs, durations, count, status, arc, min_b, result.qp_solves, error)
