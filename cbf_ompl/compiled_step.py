r"""The compiled first-order steering loop (``cbf_ompl/_first_order.c``), through ctypes.

:func:`cbf_ompl.fused_step.run_first_order` writes the exploratory and exact
steering loop of the unicycle and the single integrator out in one Python
body; ``_first_order.c`` is the same loop in C, with the closed-form box
optima of :mod:`cbf_ompl.box_qp`. It is **bit-identical** to the Python
loop: the same IEEE expressions in the same order, the C library's ``sin``,
``cos`` and ``pow`` (which CPython calls too), Python's float ``%`` and
``min``/``max`` written out, and a correctly rounded ``hypot`` of its own,
as CPython's :func:`math.hypot` is (the C library's differs in the last bit
for about 0.3% of arguments). ``tests/test_compiled_step.py`` checks the
equality over random scenes, starts and targets, and the hypot on millions
of pairs.

What stays in Python:

* QPs that the closed forms cannot settle go back to the kernel's own
  :meth:`~cbf_ompl.scalar_kernel.ScalarKernel._qp` /
  :meth:`~cbf_ompl.scalar_kernel.ScalarKernel._qp_clf` (DAQP), through a
  callback; 0.2 per planner iteration on the ``paper`` scene.
* The termination condition ``stop`` is polled through a callback every
  :data:`STOP_POLL_STEPS` steps, not before every step as the Python loop
  does (a callback costs more than a compiled step). Only when a run is
  interrupted can the two loops differ: the compiled one may take up to
  ``STOP_POLL_STEPS - 1`` more steps, each one through the same gate.
* An exception raised in a callback (a backend error, KeyboardInterrupt)
  ends the compiled run and is re-raised here as it was.

The extension is built by ``pip install`` (``setup.py``; a C compiler is
needed) and is optional: without it :func:`available` is False and the
kernel runs the Python loop. The environment variable
``CBF_OMPL_PURE_PYTHON=1`` also keeps it out, for comparisons.
"""

from __future__ import annotations

import ctypes
import importlib.util
import logging
import math
import os
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from .barriers import STRICT_FLOOR
from .fused_step import _PRETEST_BOUND
from .robots.unicycle import Unicycle
from .status import SteerStatus

if TYPE_CHECKING:
    from .scalar_kernel import ScalarKernel, ScalarTrajectory

__all__ = ["STOP_POLL_STEPS", "available", "correctly_rounded_hypot", "run_first_order_compiled", "usable"]

log = logging.getLogger(__name__)

#: Steps between two polls of the termination condition in the compiled loop.
STOP_POLL_STEPS = 16

_CALLBACK_ERROR = -1000
_STATUSES = [
    int(SteerStatus.COMPLETED),
    int(SteerStatus.REACHED),
    int(SteerStatus.INFEASIBLE),
    int(SteerStatus.UNSAFE_STEP),
    int(SteerStatus.BUDGET_EXHAUSTED),
    int(SteerStatus.STALLED),
    int(SteerStatus.INTERRUPTED),
    int(SteerStatus.PRUNED),
]
_DoubleP = ctypes.POINTER(ctypes.c_double)
_QP_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int, ctypes.c_int, _DoubleP, _DoubleP, _DoubleP)
_STOP_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int)


def _load() -> ctypes.CDLL | None:
    if os.environ.get("CBF_OMPL_PURE_PYTHON", "") not in ("", "0"):
        log.debug("CBF_OMPL_PURE_PYTHON set: the compiled steering loop is not used")
        return None
    try:
        spec = importlib.util.find_spec("cbf_ompl._first_order")
    except (ImportError, ValueError):
        spec = None
    if spec is None or not spec.origin:
        log.debug("cbf_ompl._first_order is not built: steering runs the Python loop")
        return None
    try:
        lib = ctypes.CDLL(spec.origin)
    except OSError as e:
        log.warning("cannot load %s (%s): steering runs the Python loop", spec.origin, e)
        return None
    lib.cbf_first_order.restype = ctypes.c_int
    lib.cbf_first_order.argtypes = [ctypes.c_void_p] * 8 + [_QP_CALLBACK, _STOP_CALLBACK]
    lib.cbf_hypot.restype = None
    lib.cbf_hypot.argtypes = [ctypes.c_void_p] * 3 + [ctypes.c_int64]
    return lib


_LIB = _load()


def available() -> bool:
    """Whether the compiled loop is built and loaded."""
    return _LIB is not None


def usable() -> bool:
    """:func:`available`, and this thread is not already inside a compiled run.

    A termination condition that itself steered (through a callback, in the
    middle of a run) would reuse the running call's buffers; such a nested
    run takes the Python loop instead.
    """
    return _LIB is not None and _run.kn is None


def correctly_rounded_hypot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The compiled loop's hypot on arrays of pairs (for tests; needs :func:`available`)."""
    assert _LIB is not None
    xs = np.ascontiguousarray(x, dtype=float)
    ys = np.ascontiguousarray(y, dtype=float)
    out = np.empty_like(xs)
    _LIB.cbf_hypot(xs.ctypes.data, ys.ctypes.data, out.ctypes.data, xs.size)
    return out


class _Run(threading.local):
    """One thread's running call (ctypes releases the GIL) and its reusable buffers.

    The buffers' addresses are read once (``ndarray.ctypes`` costs about a
    microsecond per access); the output buffers grow to the longest run.
    """

    kn: Any = None
    uni: bool = False
    stop: Callable[[], bool] | None = None
    error: BaseException | None = None

    def __init__(self) -> None:
        self.dp = np.zeros(41)
        self.ip = np.zeros(13 + len(_STATUSES), dtype=np.int64)
        self.ip[13:] = _STATUSES
        self.info = np.zeros(4)
        self.addresses = (self.dp.ctypes.data, self.ip.ctypes.data, self.info.ctypes.data)
        self.capacity = 0
        self.grow(256)

    def grow(self, steps: int) -> None:
        self.capacity = max(steps, 2 * self.capacity)
        self.states = np.empty((self.capacity, 3))
        self.inputs = np.empty((self.capacity, 2))
        self.out_addresses = (self.states.ctypes.data, self.inputs.ctypes.data)


_run = _Run()


@_QP_CALLBACK
def _qp_callback(exact: int, m: int, rows_p: Any, args_p: Any, u_p: Any) -> int:
    try:
        flat = rows_p[: 3 * m]
        rows = [(flat[i], flat[i + 1], flat[i + 2]) for i in range(0, 3 * m, 3)]
        a = args_p[:8]
        q = (a[0], a[1], a[2]) if _run.uni else (a[0], a[1])
        kn = _run.kn
        sol = kn._qp_clf(q, rows, a[3], a[4], a[5], a[6], a[7]) if exact else kn._qp(q, rows, a[3], a[4])
        if sol is None:
            return 0
        u_p[0], u_p[1] = sol
        return 1
    except BaseException as e:  # re-raised by run_first_order_compiled
        _run.error = e
        return -1


@_STOP_CALLBACK
def _stop_callback() -> int:
    try:
        return 1 if _run.stop() else 0  # type: ignore[misc]
    except BaseException as e:
        _run.error = e
        return -1


_NO_STOP = ctypes.cast(None, _STOP_CALLBACK)


def run_first_order_compiled(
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
    progress_window: int = 0,
    best: float = math.inf,
) -> ScalarTrajectory:
    """:func:`cbf_ompl.fused_step.run_first_order` in C (no ``track_plan``); same arguments, same result."""
    assert _LIB is not None
    robot = kn.robot
    uni = type(robot) is Unicycle
    dt = kn.dt
    geometry = kn._compiled_geometry
    if geometry is None:
        geometry = kn._compiled_geometry = _geometry(kn)
        if kn._geometry_slot is not None:
            kn._geometry_slot[4] = geometry  # kept with the culled subset's lists
    ellipses, planes, ell_addr, pl_addr = geometry
    ne, n_planes = len(ellipses), len(planes)
    hs = np.array(h, dtype=float)
    if uni:
        d = robot.lookahead
        look = robot.clf_mode == "lookahead"
        shape = (robot.v_max, -robot.v_min, robot.omega_max, -robot.omega_min)
    else:
        d, look, shape = 1.0, False, (0.0, 0.0, 0.0, 0.0)
    if exact:
        tx, ty = target[0], target[1]
        # Unicycle._error_s: the target's look-ahead point, once per run (as the Python loop).
        tl0 = target[0] + d * math.cos(target[2]) if look else 0.0
        tl1 = target[1] + d * math.sin(target[2]) if look else 0.0
        clf = (tx, ty, tl0, tl1, kn.clf_rate, 1.0 / kn.slack_weight)
    else:
        max_steps = steps
        clf = (0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    box = kn.box
    frame = robot.input_frame_s(q, dt)
    assert frame is not None
    run = _run
    run.dp[:] = (
        dt, kn.alpha1, kn.margin, d, *shape, *plan, 0.5 * (steps - 1), *clf, kn.slack_weight, tolerance, arc_limit,
        best, *kn.w_lo, *kn.w_hi, *(box if box is not None else (0.0, 0.0, 0.0, 0.0)), *frame[2:6],
        q[0], q[1], q[2] if uni else 0.0, traj.arc, STRICT_FLOOR, _PRETEST_BOUND,
    )
    run.ip[:13] = (
        uni, exact, steps, max_steps, stall_steps, progress_window, kn.max_backtracks + 1, box is not None, look,
        ne, n_planes, STOP_POLL_STEPS, traj.qp_solves,
    )
    if max_steps > run.capacity:
        run.grow(max_steps)
    n_state = 3 if uni else 2
    dp_addr, ip_addr, info_addr = run.addresses
    states_addr, inputs_addr = run.out_addresses
    run.kn, run.uni, run.stop, run.error = kn, uni, stop, None
    try:
        ret = _LIB.cbf_first_order(
            dp_addr, ip_addr, ell_addr, pl_addr, hs.ctypes.data, states_addr, inputs_addr, info_addr,
            _qp_callback, _NO_STOP if stop is None else _stop_callback,
        )
        error = run.error
    finally:
        run.kn = run.stop = run.error = None
    if ret == _CALLBACK_ERROR and error is not None:
        raise error
    if ret != 0:
        raise MemoryError("compiled steering loop: no memory for its work arrays")
    n_taken, status, arc, qp_solves = run.info.tolist()
    n = int(n_taken)
    # The C loop writes rows of n_state doubles; the buffer's rows are 3 wide.
    flat = run.states.reshape(-1)[: n * n_state].reshape(n, n_state)
    traj.states.extend(map(tuple, flat.tolist()))
    traj.inputs.extend(map(tuple, run.inputs.reshape(-1)[: 2 * n].reshape(n, 2).tolist()))  # type: ignore[arg-type]
    traj.durations.extend([dt] * n)
    traj.status = int(status)
    traj.arc = arc
    traj.qp_solves = int(qp_solves)
    return traj


def _geometry(kn: ScalarKernel) -> tuple[np.ndarray, np.ndarray, int, int]:
    """The kernel's barriers as the C loop reads them (cached on the kernel; see ScalarKernel._local)."""
    ellipses = np.array(
        [
            (cx, cy, e11, e12x2, e22, 2.0 * e11, 2.0 * e22, 0.5 * e12x2, 2.0 * lmax)
            for (cx, cy, e11, e12x2, e22), lmax in zip(kn.ellipses, kn.lambda_max)
        ],
        dtype=float,
    ).reshape(-1, 9)
    planes = np.array([(n0, n1, b, math.hypot(n0, n1)) for n0, n1, b in kn.planes], dtype=float).reshape(-1, 4)
    return ellipses, planes, ellipses.ctypes.data, planes.ctypes.data
