r"""Exact steering (the paper's ``ExtLPlanning``): the CLF-CBF-QP to a target, closed exactly.

:class:`ExactSteering` runs the CLF-CBF-QP towards each target with a step
budget, abandons attempts that stall, and completes those that get within
the tolerance by the robot's exact terminal connection, every piece through
the safety gate. :class:`_ExactRows` holds one call's per-row bookkeeping
(the plan, its reference rollout, the error history) for the lockstep
integrator of :mod:`cbf_ompl.steering.lockstep`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..geometry.barriers import BarrierSet, GradientTerms
from ..geometry.barriers.timed_set import TimedBarrierSet
from ..exceptions import ParameterError
from ..native import _core
from ..robots import Robot
from ..robots.base import FloatArray, check_positive, check_terminal_connection
from ..native.steering import exact_options
from .cbf_qp import CbfQpFilter
from .lockstep import LockstepSteering
from .result import SteeringResult, SteerStatus
from .settings import SteeringSettings

__all__ = [
    "ExactSteering",
    "SLOWER_CONNECTIONS",
    "connection_steps",
    "rows_admit",
]

#: Filtered connections the CBF rows refuse are retried this many times,
#: each slower (``Robot.terminal_connection(..., slower=k)``, k = 1, 2, 3): a
#: unicycle driving at v_max / 2**k towards an obstacle meets more rows
#: (what the retries gain: docs/performance.md, "Measurements behind
#: constants in the code"). The core's value (steer/status.hpp).
SLOWER_CONNECTIONS: int = _core.SLOWER_CONNECTIONS

# The QP answers' relative feasibility tolerance: the core's FEAS_TOL
# (native/src/steer/status.hpp), read, not repeated.
_FEAS_TOL: float = _core.FEAS_TOL


def connection_steps(tau: float, dt: float) -> tuple[int, float]:
    """Sub-steps of a terminal-connection piece held for ``tau``: ``(count, last)``.

    ``ceil(tau / dt)`` steps, each ``dt`` but the last, which is the
    remainder ``tau - (count - 1) dt`` (exactly ``dt`` when ``tau`` is a whole
    number of steps up to rounding). The core's ``Steerer::connection_steps``
    computes the same with the same IEEE operations.
    """
    k = math.ceil(tau / dt - 1e-9)
    steps = max(1, int(k))
    last = tau - float(steps - 1) * dt
    if abs(last - dt) <= 1e-9 * dt:
        last = dt
    return steps, last


def rows_admit(
    filt: CbfQpFilter, q: FloatArray, w: FloatArray, h: FloatArray | None = None, t: FloatArray | None = None
) -> NDArray[np.bool_]:
    """Whether physical inputs ``w`` meet every row of the CBF-QP at states ``q`` (to the QP tolerance).

    The test every QP answer passes (a row ``a.u <= b`` holds when
    ``a.u <= b + 1e-7 (1 + |b|)``), on :math:`u` = ``input_to_control(q, w)``;
    the filter returns such an input (essentially) unchanged. ``t``: the
    states' times (moving obstacles).
    """
    robot = filt.robot
    u = robot.input_to_control(q, w)
    A, b, lb, ub = filt.constraints(q, h, t)
    ok = (np.einsum("nkm,nm->nk", A, u) <= b + _FEAS_TOL * (1.0 + np.abs(b))).all(axis=1)
    if lb is not None:
        ok &= (u >= lb - _FEAS_TOL * (1.0 + np.abs(lb))).all(axis=1)
    if ub is not None:
        ok &= (u <= ub + _FEAS_TOL * (1.0 + np.abs(ub))).all(axis=1)
    return ok  # type: ignore[no-any-return]


class ExactSteering(LockstepSteering):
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
    robot, barriers, settings, native, **overrides
        As for :class:`~cbf_ompl.steering.ExploratorySteering`; exact
        steering also reads the settings' ``clf_rate`` (:math:`c_3`) and
        ``slack_weight`` (:math:`w_\delta`).
    max_steps
        Step budget :math:`T`; suggested range ``[10, 2000]``, default 300.
    tolerance
        Success radius on the target error (m; for the double integrator the
        norm of the position and velocity errors); suggested ``[1e-3, 0.5]``,
        default 0.02.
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
    filtered_connection
        If True, every sub-step of the terminal connection must also meet
        the CBF-QP's rows at its start (to the QP tolerance, as every QP
        answer), so that the whole trajectory is a motion of the CBF-QP
        filter: an OMPL control setup's
        :class:`~cbf_ompl.ompl_edge.propagator.CbfQpPropagator` then returns
        every input unchanged when a control path is replayed. The planner
        sets it in control setups. A connection the rows refuse is tried
        again slower, up to :data:`SLOWER_CONNECTIONS` times. Default False:
        the rows are a sufficient condition the gate does not need (on
        ``paper`` about a third of the unicycle's connections within 1.2 m
        fail them at full speed), so geometric planning keeps the connection.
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
        barriers: BarrierSet | TimedBarrierSet,
        settings: SteeringSettings | None = None,
        *,
        max_steps: int = 300,
        tolerance: float = 0.02,
        stall_steps: int = 40,
        progress_window: int = 20,
        connect: bool = True,
        connect_on_stall: bool = True,
        reference: str = "zero",
        filtered_connection: bool = False,
        native: bool = True,
        **overrides: Any,
    ) -> None:
        check_terminal_connection(robot)
        super().__init__(robot, barriers, settings, native=native, **overrides)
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
        if not isinstance(filtered_connection, (bool, np.bool_)):
            raise ParameterError("filtered_connection", filtered_connection, "must be True or False")
        self.filtered_connection = bool(filtered_connection)

    @property
    def tracks_plan(self) -> bool:
        """Whether the CLF's nominal input is the open-loop plan (``reference="plan"``, robots whose CLF does not track it)."""
        return self._track_plan

    def steer(
        self,
        starts: FloatArray,
        targets: FloatArray,
        stop: Callable[[], bool] | None = None,
        *,
        cost_offsets: FloatArray | None = None,
        cost_bounds: FloatArray | None = None,
        shared_bound: bool = False,
        t0: Any = 0.0,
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
        t0
            The time of the starts [s], a scalar or one per lane (as for
            :meth:`ExploratorySteering.steer`; the terminal connection
            continues from the row's time at its end).
        """
        starts, targets = self._check_pairs(starts, targets)
        times = self.start_times(t0, len(starts))
        if self.core is not None:
            return self._steer_native(starts, targets, stop, cost_offsets, cost_bounds, shared_bound, times)
        rows = _ExactRows(self, starts, targets)
        result = self._run(
            starts, targets, self.max_steps, rows.controller, rows.finished, rows.initial_status(), stop, times
        )
        return self._connect(result, targets, times) if self.connect else result

    def _steer_native(
        self,
        starts: FloatArray,
        targets: FloatArray,
        stop: Callable[[], bool] | None,
        cost_offsets: FloatArray | None,
        cost_bounds: FloatArray | None,
        shared_bound: bool,
        times: FloatArray,
    ) -> SteeringResult:
        """:meth:`steer` in the native core (checked pairs; ``times`` the starts' times, for moving barriers)."""
        N = len(starts)
        offsets = np.zeros(N) if cost_offsets is None else np.asarray(cost_offsets, dtype=float)
        bounds = np.full(N, np.inf) if cost_bounds is None else np.asarray(cost_bounds, dtype=float)
        if offsets.shape != (N,) or bounds.shape != (N,):
            raise ParameterError("cost_offsets/cost_bounds", (offsets.shape, bounds.shape), f"must have shape ({N},)")
        assert self.core is not None
        arrays = self.core.exact(
            starts,
            targets,
            exact_options(self),
            np.ascontiguousarray(offsets),
            np.ascontiguousarray(bounds),
            bool(shared_bound),
            stop,
            np.ascontiguousarray(times, dtype=float),
        )
        return self._packed(arrays, targets)

    def _connection_states(
        self, q: FloatArray, target: FloatArray, t_start: float = 0.0
    ) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """The connection ``q -> target`` from time ``t_start`` (:meth:`_connection_at`), filtered ones retried slower, or None."""
        tries = SLOWER_CONNECTIONS if self.filtered_connection else 0
        for slower in range(tries + 1):
            conn = self._connection_at(q, target, slower, t_start)
            if conn is not None:
                return conn
        return None

    def _connection_at(
        self, q: FloatArray, target: FloatArray, slower: int, t_start: float = 0.0
    ) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """States, inputs and durations of the exact connection ``q -> target`` at the step size, or None.

        Each piece ``(w, tau)`` is integrated in :func:`connection_steps`
        sub-steps (every integration state is in the trajectory), each
        through the safety gate; with ``filtered_connection`` each must also
        meet the CBF-QP's rows at its start to the QP tolerance
        (:func:`rows_admit`), so that the connection is a motion of the
        CBF-QP filter, which returns such an input unchanged: a control path
        replays through :class:`~cbf_ompl.ompl_edge.propagator.CbfQpPropagator`.
        The core's ``Steerer::connection`` is the same.
        """
        robot, dt = self.robot, self.dt
        pieces = robot.terminal_connection(q, target, dt=dt, slower=slower)
        if pieces is None:
            return None
        lo, hi = robot.input_low, robot.input_high
        states, w_rows, taus = [q], [], []
        for j, (w, tau) in enumerate(pieces):
            if not (np.all(w >= lo) and np.all(w <= hi) and tau > 0.0):
                return None
            steps, last = connection_steps(float(tau), dt)
            for k in range(steps):
                h = dt if k + 1 < steps else last
                nxt = robot.integrate(states[-1][None, :], w[None, :], h)[0]
                if j == len(pieces) - 1 and k + 1 == steps:
                    # Snap rounding away so the end is bit-identical to the target;
                    # the gate below checks the snapped segment.
                    diff = nxt - target
                    for a in robot.angle_indices:
                        diff[a] = np.mod(diff[a] + np.pi, 2.0 * np.pi) - np.pi
                    if np.abs(diff).max() > 1e-6:
                        return None
                    nxt = target.copy()
                states.append(nxt)
                w_rows.append(w)
                taus.append(h)
        if not w_rows:
            return np.empty((0, robot.state_dim)), np.empty((0, robot.control_dim)), np.empty(0)
        st = np.array(states)
        w_all = np.array(w_rows, dtype=float).reshape(-1, robot.control_dim)
        h_all = np.array(taus, dtype=float)
        # The sub-steps' start times, summed in order from the row's time.
        t_all = np.cumsum(np.concatenate([[t_start], h_all]))[:-1]
        h0 = self.barrier_values(robot.position(st[:-1]), t_all)
        if self.filtered_connection and not rows_admit(self.filter, st[:-1], w_all, h0, t_all).all():
            return None
        if not self._gate(st[:-1], st[1:], h0, w_all, h_all, None, t_all)[0].all():
            return None
        return st[1:], w_all, h_all

    def _connect(self, result: SteeringResult, targets: FloatArray, t0: FloatArray | None = None) -> SteeringResult:
        reached = result.status == SteerStatus.REACHED
        stalled = (result.status == SteerStatus.STALLED) if self.connect_on_stall else np.zeros_like(reached)
        rows = np.flatnonzero(reached | stalled)
        if not len(rows):
            return result
        extra: dict[int, tuple[FloatArray, FloatArray, FloatArray]] = {}
        status = result.status.copy()
        # Each row's time at its end: its start time plus its durations, summed in order.
        start = np.zeros(len(result.status)) if t0 is None else t0
        t_end = np.cumsum(np.concatenate([start[:, None], result.durations], axis=1), axis=1)[:, -1]
        for i in rows:
            conn = self._connection_states(result.end_states[i], targets[i], float(t_end[i]))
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
            t_conn = np.cumsum(np.concatenate([[t_end[i]], tau]))[1:]
            min_b[i] = min(min_b[i], float(self.barrier_minimum(pos(st), t_conn).min()))
            error[i] = 0.0
        for i in rows:
            if status[i] == SteerStatus.REACHED and int(i) not in extra:
                error[i] = float(self.robot.target_error(result.end_states[i : i + 1], targets[i : i + 1])[0])
        return SteeringResult(states, inputs, durations, count, status, arc, min_b, result.qp_solves, error)


class _ExactRows:
    """One reference-path :meth:`ExactSteering.steer` call: its controller and its stopping rule, per row.

    Holds the open-loop plan, its free-space rollout (for robots whose CLF
    tracks it), and each row's best error, the step of its last 0.1% gain
    and its error history (for the progress window).
    """

    def __init__(self, steering: ExactSteering, starts: FloatArray, targets: FloatArray) -> None:
        robot, dt = steering.robot, steering.dt
        self.steering = steering
        self.targets = targets
        N = len(starts)
        self.plan = plan = robot.open_loop(starts, targets, dt)
        # The reference rollout of the plan (free-space dynamics), then the
        # target; only robots whose CLF tracks it need it.
        K = int(min(plan.steps.max(), steering.max_steps)) if robot.clf_tracks_reference else 0
        ref = np.empty((N, K + 1, robot.state_dim))
        ref[:, 0] = starts
        x = starts.copy()
        for k in range(K):
            live = k < plan.steps
            u = plan.control(k)
            x_next = robot.integrate(x, robot.control_to_input(x, u), dt)
            x = np.where(live[:, None], x_next, targets)
            ref[:, k + 1] = x
        self.K, self.ref = K, ref
        self.best = robot.target_error(starts, targets)
        self.last_gain = np.zeros(N, dtype=np.int64)
        W = steering.progress_window
        self.err_hist = np.zeros((N, steering.max_steps)) if W else None

    def initial_status(self) -> NDArray[np.int8]:
        """REACHED for the rows that start within tolerance, RUNNING for the rest."""
        done = self.best <= self.steering.tolerance
        return np.where(done, SteerStatus.REACHED, SteerStatus.RUNNING).astype(np.int8)

    def controller(
        self, k: int, rows: NDArray[np.int64], qa: FloatArray, ha: FloatArray, grad: GradientTerms, ta: FloatArray
    ) -> tuple[FloatArray, NDArray[np.bool_], NDArray[np.bool_]]:
        """The CLF-CBF-QP solution of step ``k`` for ``rows`` at states ``qa``."""
        steering, plan, targets = self.steering, self.plan, self.targets
        robot = steering.robot
        kk = min(k, self.K)
        live = k < plan.steps[rows]
        # Once a row's plan has ended its reference is the target itself
        # (not the rolled-out end of the plan, which differs by rounding),
        # so a row steers the same alone as in any batch.
        q_ref = np.where(live[:, None], self.ref[rows, kk], targets[rows])
        u_ref = np.where(live[:, None], plan.control(k, rows), 0.0)
        V, lf_v, lg_v, u_nom = robot.clf(qa, targets[rows], q_ref, u_ref)
        if steering.tracks_plan:
            u_nom = u_ref
            if not live.all():
                # The fresh plan only for rows whose own plan has ended.
                tail = robot.tail_reference(qa, targets[rows], steering.dt)
                u_nom = np.where(live[:, None], u_ref, 0.0 if tail is None else tail)
        res = steering.filter.filter_clf(qa, u_nom, V, lf_v, lg_v, ha, grad, ta)
        return res.u, res.found, res.used_qp

    def finished(self, k: int, rows: NDArray[np.int64], qn: FloatArray) -> NDArray[np.int8]:
        """Status of ``rows`` after step ``k`` reached ``qn``: REACHED, STALLED, BUDGET_EXHAUSTED or RUNNING."""
        steering = self.steering
        tolerance, max_steps, W = steering.tolerance, steering.max_steps, steering.progress_window
        best, last_gain, err_hist = self.best, self.last_gain, self.err_hist
        err = steering.robot.target_error(qn, self.targets[rows])
        improved = err < best[rows] * (1.0 - 1e-3)
        best[rows] = np.minimum(best[rows], err)
        last_gain[rows] = np.where(improved, k, last_gain[rows])
        out = np.full(len(rows), SteerStatus.RUNNING, dtype=np.int8)
        past_plan = k >= self.plan.steps[rows]
        out[past_plan & (k - last_gain[rows] >= steering.stall_steps)] = SteerStatus.STALLED
        if err_hist is not None:
            err_hist[rows, k] = err
            if k >= W:
                gain = err_hist[rows, k - W] - err
                slow = gain * (max_steps - 1 - k) < W * (err - tolerance)
                out[past_plan & slow] = SteerStatus.STALLED
        out[k + 1 >= max_steps] = SteerStatus.BUDGET_EXHAUSTED
        out[err <= tolerance] = SteerStatus.REACHED
        return out
