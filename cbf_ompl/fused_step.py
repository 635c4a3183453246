r"""Fused steering loops for the first-order robots of this package.

:class:`~cbf_ompl.scalar_kernel.ScalarKernel` runs one trajectory in plain
floats, but each step still goes through a dozen method calls (the robot's
``*_s`` model, the rows, the feasibility test, the gate, the integration)
and builds a few tuples to pass between them; at ~13 us a step that
dispatch is a good part of the cost. For the unicycle (look-ahead control)
and the single integrator the whole step fits in one loop body, so this
module runs the kernel's exploratory and exact steering loops with the
robot's scalar model, the HOCBF rows, the feasibility test of the
closed-form candidate, the input conversion and clamp, the closed-form
integration, the chord deviation and the safety gate written out inline.

**Bit-identical to the generic loop.** Every quantity is computed by the
same floating-point expression, with the same operands in the same order,
as in :class:`~cbf_ompl.scalar_kernel.ScalarKernel` and the robots' ``*_s``
methods (Python evaluates ``a * b * c`` as ``(a * b) * c``, so a constant
prefix such as ``2.0 * e11`` is precomputed without changing a bit). What
differs is only *when* things are computed:

* ``cos`` and ``sin`` of the heading are computed once per state, not in
  each of the CLF, rows, input conversion and target-error calls;
* the look-ahead point of the target is computed once per run;
* the gate tests each barrier as soon as its value at the new state is
  known, instead of first computing every value; a step is accepted if and
  only if every test passes, so the verdict and the new barrier values are
  the same. The gate itself (strict positivity of the ellipses at the new
  state, the exact segment minimum of every barrier over the chord, lowered
  by the tube bound when the motion is curved) is the same arithmetic as
  :meth:`~cbf_ompl.scalar_kernel.ScalarKernel._gate`.

The QP (a step whose candidate breaks a row) is delegated to the kernel's
own :meth:`~cbf_ompl.scalar_kernel.ScalarKernel._qp` and
:meth:`~cbf_ompl.scalar_kernel.ScalarKernel._qp_clf` with the same rows, so
the closed-form box optima and DAQP are shared, not copied.
``tests/test_fused_step.py`` compares this loop with the generic one for
exact equality over random scenes, starts and targets.

Only the exact classes :class:`~cbf_ompl.robots.Unicycle` and
:class:`~cbf_ompl.robots.SingleIntegrator` are fused (a subclass might
override a scalar method this module inlines); see :func:`fused_model`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from .barriers import STRICT_FLOOR
from .robots.base import Robot
from .robots.single_integrator import SingleIntegrator
from .robots.unicycle import Unicycle
from .status import SteerStatus

if TYPE_CHECKING:
    from .scalar_kernel import ScalarKernel, ScalarTrajectory

__all__ = ["fused_model", "run_first_order"]

_COMPLETED = int(SteerStatus.COMPLETED)
_REACHED = int(SteerStatus.REACHED)
_INFEASIBLE = int(SteerStatus.INFEASIBLE)
_UNSAFE_STEP = int(SteerStatus.UNSAFE_STEP)
_BUDGET_EXHAUSTED = int(SteerStatus.BUDGET_EXHAUSTED)
_STALLED = int(SteerStatus.STALLED)
_INTERRUPTED = int(SteerStatus.INTERRUPTED)
_PRUNED = int(SteerStatus.PRUNED)
# Same values as scalar_kernel's (the pretest decides which test of the gate runs, never its verdict).
_LOWER_BOUND_SLACK = 1e-9
_PRETEST_BOUND = STRICT_FLOOR + _LOWER_BOUND_SLACK
_PI = math.pi
_TWO_PI = 2.0 * math.pi


def fused_model(robot: Robot) -> str | None:
    """Which fused loop fits ``robot``: ``"unicycle"``, ``"single-integrator"`` or None.

    Exact type checks: a subclass may override a scalar method that the
    fused loop writes out inline, and then only the generic loop is right.
    """
    if type(robot) is Unicycle:
        return "unicycle"
    if type(robot) is SingleIntegrator:
        return "single-integrator"
    return None


def run_first_order(
    kn: ScalarKernel,
    traj: ScalarTrajectory,
    q: tuple[float, ...],
    h: list[float],
    plan: tuple[float, float, float, float],
    steps: int,
    stop: Callable[[], bool] | None,
    *,
    exact: bool,
    target: tuple[float, ...] = (),
    max_steps: int = 0,
    tolerance: float = 0.0,
    stall_steps: int = 0,
    arc_limit: float = math.inf,
    track_plan: bool = False,
    progress_window: int = 0,
    best: float = math.inf,
) -> ScalarTrajectory:
    """The kernel's steering loop for a first-order robot, one fused step at a time.

    Parameters
    ----------
    kn
        The (culled) kernel; its robot must satisfy :func:`fused_model`.
    traj
        The run's trajectory, holding only the start state ``q``; filled in
        and returned.
    q, h
        Start state and its barrier values (``kn``'s barriers, ellipses
        first); the caller has checked that the start is admissible.
    plan
        ``(a0, a1, b0, b1)``: the open-loop control at step ``k`` is
        ``(a0 + b0 s, a1 + b1 s)`` with ``s = k - (steps - 1) / 2``.
    steps
        Horizon of the open-loop plan.
    stop
        Polled before every step (INTERRUPTED when it returns True).
    exact
        False: exploratory steering (the plan's control filtered by the
        CBF-QP, ``steps`` steps, then COMPLETED). True: exact steering
        (the CLF-CBF-QP towards ``target``) with the remaining keyword
        arguments as in :meth:`~cbf_ompl.scalar_kernel.ScalarKernel._exact`;
        ``best`` is the target error at the start.

    Returns
    -------
    ScalarTrajectory
        ``traj``, with the same states, inputs, status, arc length and QP
        count as the generic loop.
    """
    robot = kn.robot
    uni = type(robot) is Unicycle
    dt = kn.dt
    al1 = kn.alpha1
    margin = kn.margin
    max_tries = kn.max_backtracks + 1
    # Per-ellipse constants: (cx, cy, e11, e12x2, e22, 2 e11, 2 e22, e12x2 / 2, 2 lambda_max).
    ellipses = [
        (cx, cy, e11, e12x2, e22, 2.0 * e11, 2.0 * e22, 0.5 * e12x2, 2.0 * lmax)
        for (cx, cy, e11, e12x2, e22), lmax in zip(kn.ellipses, kn.lambda_max)
    ]
    ne = len(ellipses)
    planes = [(n0, n1, b, math.hypot(n0, n1)) for n0, n1, b in kn.planes]
    w_lo0, w_lo1 = kn.w_lo
    w_hi0, w_hi1 = kn.w_hi
    box = kn.box
    if box is not None:
        box_lo0, box_lo1, box_hi0, box_hi1 = box
    if uni:
        d = robot.lookahead
        v_max, v_min_neg = robot.v_max, -robot.v_min
        om_max, om_min_neg = robot.omega_max, -robot.omega_min
        look = robot.clf_mode == "lookahead"
    else:
        d = 1.0
        look = False
    a0, a1, b0, b1 = plan
    mid = 0.5 * (steps - 1)
    if exact:
        tx, ty = target[0], target[1]
        # Unicycle._error_s: the target's look-ahead point, once per run.
        if look:
            tl0 = target[0] + d * math.cos(target[2])
            tl1 = target[1] + d * math.sin(target[2])
        c3, inv_w = kn.clf_rate, 1.0 / kn.slack_weight
        last_gain = 0
        W = progress_window
        errs: list[float] = []
    else:
        max_steps = steps
    x, y = q[0], q[1]
    if uni:
        th = q[2]
        c, s = math.cos(th), math.sin(th)
    else:
        c, s = 1.0, 0.0
    if exact:
        if look:
            e0 = (x + d * c) - tl0
            e1 = (y + d * s) - tl1
        else:
            e0 = x - tx
            e1 = y - ty
    # Robot.ref_input_matrix_s: B = e e^T for the unicycle, the identity for the integrator.
    if not uni:
        b00, bcs, b11 = 1.0, 0.0, 1.0
    states_append = traj.states.append
    inputs_append = traj.inputs.append
    durations_append = traj.durations.append
    arc = traj.arc
    qp_solves = traj.qp_solves
    status = _BUDGET_EXHAUSTED if exact else _COMPLETED
    for k in range(max_steps):
        if stop is not None and stop():
            status = _INTERRUPTED
            break
        # ------------------------------------------------ candidate control
        if k < steps:
            sk = k - mid
            ur0, ur1 = a0 + b0 * sk, a1 + b1 * sk
        else:
            ur0 = ur1 = 0.0
        if exact:
            # clf_s of both robots: V = |e|^2, LfV = 0, LgV = 2 e, u_nom = 0.
            V = e0 * e0 + e1 * e1
            LfV = 0.0
            L0, L1 = 2.0 * e0, 2.0 * e1
            un0 = un1 = 0.0
            if track_plan:
                if k < steps:
                    un0, un1 = ur0, ur1
                else:
                    tail = robot.tail_reference_s(q, target, dt)
                    un0, un1 = (0.0, 0.0) if tail is None else tail
            beta = -LfV - c3 * V
            excess = L0 * un0 + L1 * un1 - beta
            lam = 2.0 * excess / (L0 * L0 + L1 * L1 + inv_w) if excess > 0.0 else 0.0
            u0, u1 = un0 - 0.5 * lam * L0, un1 - 0.5 * lam * L1
        else:
            u0, u1 = ur0, ur1
        # ------------------------------------------------ rows and feasibility
        # ScalarKernel._rows (the ref_input_matrix_s branch) and _feasible in one pass.
        if uni:
            b00 = c * c
            bcs = c * s
            b11 = s * s
        rows = []
        gxs = []
        gys = []
        feasible = True
        for (cx, cy, _, e12x2, _, e11x2, e22x2, _, _), hv in zip(ellipses, h):
            dx = x - cx
            dy = y - cy
            gx = e11x2 * dx + e12x2 * dy
            gy = e12x2 * dx + e22x2 * dy
            gxs.append(gx)
            gys.append(gy)
            r0 = -(gx * b00 + gy * bcs)
            r1 = -(gx * bcs + gy * b11)
            rb = al1 * (hv - margin) if margin else al1 * hv
            rows.append((r0, r1, rb))
            if feasible and r0 * u0 + r1 * u1 > rb:
                feasible = False
        if planes:
            for j, (n0, n1, _, _) in enumerate(planes):
                hv = h[ne + j]
                r0 = n0 * b00 + n1 * bcs
                r1 = n0 * bcs + n1 * b11
                rb = al1 * (hv - margin) if margin else al1 * hv
                rows.append((r0, r1, rb))
                if feasible and r0 * u0 + r1 * u1 > rb:
                    feasible = False
        if uni:
            # Unicycle.extra_rows_s: v_min <= e.u <= v_max, omega_min <= n.u / d <= omega_max.
            nc, ns = -c, -s
            r20, r21 = -s / d, c / d
            r30, r31 = s / d, -c / d
            rows.append((c, s, v_max))
            rows.append((nc, ns, v_min_neg))
            rows.append((r20, r21, om_max))
            rows.append((r30, r31, om_min_neg))
            if feasible and (
                c * u0 + s * u1 > v_max
                or nc * u0 + ns * u1 > v_min_neg
                or r20 * u0 + r21 * u1 > om_max
                or r30 * u0 + r31 * u1 > om_min_neg
            ):
                feasible = False
        if feasible and box is not None and not (box_lo0 <= u0 <= box_hi0 and box_lo1 <= u1 <= box_hi1):
            feasible = False
        if not feasible:
            qp_solves += 1
            sol = kn._qp_clf(q, rows, un0, un1, L0, L1, beta) if exact else kn._qp(q, rows, ur0, ur1)
            if sol is None:
                status = _INFEASIBLE
                break
            u0, u1 = sol
        # ------------------------------------------------ input, integration, gate
        # ScalarKernel._advance: the physical input, clamped, halved on a refused step.
        if uni:
            w0, w1 = c * u0 + s * u1, (-s * u0 + c * u1) / d
        else:
            w0, w1 = u0, u1
        w0 = w_lo0 if w0 < w_lo0 else (w_hi0 if w0 > w_hi0 else w0)
        w1 = w_lo1 if w1 < w_lo1 else (w_hi1 if w1 > w_hi1 else w1)
        accepted = False
        for attempt in range(max_tries):
            if attempt:
                w0 *= 0.5
                w1 *= 0.5
            if uni:
                # Unicycle.integrate_s (a circular arc) and chord_deviation_s (its sagitta).
                half = 0.5 * w1 * dt
                chord = w0 * dt * (math.sin(half) / half if half != 0.0 else 1.0)
                mid_yaw = th + half
                yaw = (th + w1 * dt + _PI) % _TWO_PI - _PI
                x1 = x + chord * math.cos(mid_yaw)
                y1 = y + chord * math.sin(mid_yaw)
                ahalf = abs(half)  # chord_deviation_s's abs(0.5 * w1 * dt)
                deviation = abs(w0) * dt * math.sin(0.5 * ahalf) ** 2 / ahalf if ahalf > 0.0 else 0.0
            else:
                x1 = x + w0 * dt
                y1 = y + w1 * dt
                deviation = 0.0
            # ScalarKernel._gate (state_limits_ok_s is True for both robots).
            ddx = x1 - x
            ddy = y1 - y
            curved = deviation > 0.0
            length = math.hypot(ddx, ddy) if curved else 0.0
            h1 = []
            for (cx, cy, e11, e12x2, e22, _, _, e12h, lmax2), gx, gy, h0 in zip(ellipses, gxs, gys, h):
                dx = x1 - cx
                dy = y1 - cy
                v1 = e11 * dx * dx + e12x2 * dx * dy + e22 * dy * dy - 1.0
                if not v1 > STRICT_FLOOR:
                    break
                h1.append(v1)
                slope = (math.hypot(gx, gy) + lmax2 * length) * deviation if curved else 0.0
                # Convexity: h(p0 + s d) >= h(p0) + s grad(h)(p0).d >= h0 + min(0, grad.d).
                lin_g = gx * ddx + gy * ddy
                if h0 + (lin_g if lin_g < 0.0 else 0.0) - slope > _PRETEST_BOUND:
                    continue
                dx0 = x - cx
                dy0 = y - cy
                quad = e11 * ddx * ddx + e12x2 * ddx * ddy + e22 * ddy * ddy
                lin = e11 * dx0 * ddx + e12h * (dx0 * ddy + dy0 * ddx) + e22 * dy0 * ddy
                sm = -lin / quad if quad > 0.0 else 0.0
                sm = 0.0 if sm < 0.0 else (1.0 if sm > 1.0 else sm)
                dx = (x + sm * ddx) - cx
                dy = (y + sm * ddy) - cy
                inner = e11 * dx * dx + e12x2 * dx * dy + e22 * dy * dy - 1.0
                # min(h0, v1, inner), as the builtin picks it.
                seg_min = h0
                if v1 < seg_min:
                    seg_min = v1
                if inner < seg_min:
                    seg_min = inner
                if not seg_min - slope > STRICT_FLOOR:
                    break
            else:
                passed = True
                for j, (n0, n1, b, norm) in enumerate(planes):
                    v1 = b - (x1 * n0 + y1 * n1)
                    if not v1 >= 0.0:
                        passed = False
                        break
                    if curved:
                        h0 = h[ne + j]
                        # min(h0, v1), as the builtin picks it.
                        if not (v1 if v1 < h0 else h0) - norm * deviation >= 0.0:
                            passed = False
                            break
                    h1.append(v1)
                if passed:
                    accepted = True
                    break
        if not accepted:
            status = _UNSAFE_STEP
            break
        q1 = (x1, y1, yaw) if uni else (x1, y1)
        states_append(q1)
        inputs_append((w0, w1))
        durations_append(dt)
        arc += math.hypot(x1 - x, y1 - y)
        q, h, x, y = q1, h1, x1, y1
        if uni:
            th = yaw
            c, s = math.cos(th), math.sin(th)
        if not exact:
            continue
        # ------------------------------------------------ exact steering's termination rules
        if arc + math.hypot(x - tx, y - ty) >= arc_limit:
            status = _PRUNED
            break
        if look:
            e0 = (x + d * c) - tl0
            e1 = (y + d * s) - tl1
        else:
            e0 = x - tx
            e1 = y - ty
        err = math.hypot(e0, e1)
        if err < best * (1.0 - 1e-3):
            last_gain = k
        if err < best:
            best = err
        if err <= tolerance:
            status = _REACHED
            break
        if k + 1 >= max_steps:
            status = _BUDGET_EXHAUSTED
            break
        if k >= steps and k - last_gain >= stall_steps:
            status = _STALLED
            break
        if W:
            errs.append(err)
            if k >= steps and k >= W and (errs[k - W] - err) * (max_steps - 1 - k) < W * (err - tolerance):
                status = _STALLED
                break
    traj.status = status
    traj.arc = arc
    traj.qp_solves = qp_solves
    return traj
