r"""Moving scenes at the OMPL boundary: the space-time state space, speed limit and state access.

A scene whose obstacles move (:attr:`Scene.motions <cbf_ompl.geometry.scene.Scene.motions>`)
is planned by OMPL's geometric planners in OMPL's own
``ob.SpaceTimeStateSpace(robot_space, v_max)``: component 0 is the robot's
state space as :func:`~cbf_ompl.ompl_edge.setups.make_state_space` builds it
for a static scene, component 1 is the time :math:`t` [s] from the start
(``ob.TimeStateSpace``). The pieces of :func:`~cbf_ompl.ompl_edge.setups.make_geometric_setup` on a moving scene:

- **State space** (:func:`make_space_time_space`), time weight 0 (OMPL's
  distance is the spatial one inside the reachable cone). ``vMax`` is the largest
  Euclidean speed of the robot's reference point (:func:`euclidean_speed`),
  so OMPL's distance, which is infinite for a pair farther apart than
  ``vMax * dt``, is finite for every motion the validator can accept (on
  the 2.0.1 wheel it is finite for pairs backward in time too: the motion
  validator refuses those). The time component is unbounded
  by default and its sampler then draws only :math:`t = 0`; it is bounded to
  :math:`[0, T]`, ``T`` the *horizon* (:func:`default_horizon`).
- **Validity** (:class:`~cbf_ompl.ompl_edge.spacetime_checks.SpaceTimeValidityChecker`): the robot's own limits
  at component 0 and its reference point free *at the state's time*.
- **Motions** (:class:`~cbf_ompl.ompl_edge.spacetime_checks.SpaceTimeMotionValidator`): ``(p_0, t_0) -> (p_1,
  t_1)`` is valid when :math:`t_1 \ge t_0`, the robot can cover the step in
  :math:`t_1 - t_0` at its speed limit (:func:`min_duration`), its limits hold
  at the end state, and the straight segment at linearly interpolated times
  (OMPL's own interpolation of this space) is free, exactly.
- **Goal** (:class:`~cbf_ompl.ompl_edge.spacetime_checks.SpaceTimeGoal`): the scene's goal disc in position at any
  time in the horizon.

:func:`~cbf_ompl.ompl_edge.setups.make_control_setup` builds the same
space, checker, goal and start for a moving scene's ``oc.SimpleSetup``
(the control space is the robot's; the propagator advances time,
:mod:`cbf_ompl.ompl_edge.propagator`).

The "free at times" math is :mod:`cbf_ompl.geometry.timed`
(``point_free_at``, ``segment_free_at``; the callbacks ask them through
:func:`timed_questions`, natively where the core has them). States
are read and written with :func:`read_state` / :func:`write_state`, states
that OMPL hands to Python through :class:`StateReader`. The checkers are in
:mod:`cbf_ompl.ompl_edge.spacetime_checks`.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from ompl import base as ob

from ..exceptions import ParameterError
from ..geometry.scene import Scene
from ..robots import Robot

__all__ = [
    "RANGE_FRACTION",
    "SPEED_RTOL",
    "StateReader",
    "TIME_WEIGHT",
    "check_horizon",
    "configure_stock_planner",
    "default_horizon",
    "euclidean_speed",
    "is_space_time",
    "make_space_time_space",
    "min_duration",
    "path_times",
    "read_state",
    "robot_component",
    "state_time",
    "timed_questions",
    "verify_at_times",
    "write_state",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: Relative slack of the speed test (dynamics, not safety): a step at
#: exactly the limit, computed as ``p + u dt`` in floats, may exceed it in
#: the last bits. Collision freedom is tested exactly, without slack.
SPEED_RTOL = 1e-9
#: Weight of the time component in OMPL's distance (see :func:`make_space_time_space`).
TIME_WEIGHT = 0.0
# Index of the time component in ob.SpaceTimeStateSpace.
_TIME = 1


# ---------------------------------------------------------------- speed


def _speed_box(robot: Robot) -> tuple[float, float | None, str]:
    """``(horizontal speed, vertical speed or None, norm)`` of the robot's reference point.

    norm ``"max"``: every axis at most the speed (the integrators' boxes);
    ``"euclid"``: the planar speed, and in 3-D the climb rate separately
    (the unicycles).
    """
    name = type(robot).__name__
    v = getattr(robot, "v_max", None)
    if v is None or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise ParameterError("robot", robot.name, "has no positive v_max: no speed limit for the space-time setup")
    if name in ("SingleIntegrator", "DoubleIntegrator"):
        return float(v), None, "max"
    v_abs = max(float(v), -float(getattr(robot, "v_min", 0.0)))
    if robot.workspace_dim == 3:
        return v_abs, float(getattr(robot, "vz_max", v_abs)), "euclid"
    return v_abs, None, "euclid"


def min_duration(robot: Robot, p0: Any, p1: Any) -> float:
    r"""The shortest time [s] in which the robot's reference point can go from ``p0`` to ``p1``.

    Single and double integrator: the max-norm box, :math:`\max_i |\Delta p_i| / v_{max}`.
    Unicycle: :math:`|\Delta p| / \max(v_{max}, -v_{min})` in 2-D; in 3-D the
    larger of the horizontal distance over that speed and :math:`|\Delta z| / v_{z,max}`.
    A robot of one's own with a ``v_max``: the Euclidean distance over it.
    """
    v, vz, norm = _speed_box(robot)
    d = [float(b) - float(a) for a, b in zip(p0, p1, strict=True)]
    if norm == "max":
        return max(abs(x) for x in d) / v
    if vz is not None:
        # The 3-D unicycle: its heading plane (the first two axes) at v, the climb at vz.
        return max(math.sqrt(d[0] * d[0] + d[1] * d[1]) / v, abs(d[2]) / vz)
    return math.sqrt(sum(x * x for x in d)) / v


def euclidean_speed(robot: Robot) -> float:
    """The largest Euclidean speed of the reference point [m/s] (``vMax`` of the space-time space)."""
    v, vz, norm = _speed_box(robot)
    if norm == "max":
        return v * math.sqrt(robot.workspace_dim)
    return math.sqrt(v * v + vz * vz) if vz is not None else v


# ---------------------------------------------------------------- space and states


def is_space_time(space: Any) -> bool:
    """Whether ``space`` is an ``ob.SpaceTimeStateSpace``."""
    return isinstance(space, ob.SpaceTimeStateSpace)


def default_horizon(scene: Scene, robot: Robot) -> float:
    """The default time horizon [s]: four times the time to cross the bounds' diagonal at the speed limit.

    Our planners' paths keep the CBF's slow-downs and waits (the single
    integrator crossed ``corridor_crossing`` in 33 s, twice the diagonal
    time); a path state past the horizon fails the validity checker.
    """
    lo = [float(b[0]) for b in scene.bounds]
    hi = [float(b[1]) for b in scene.bounds]
    return 4.0 * _min_duration_euclid(robot, lo, hi)


def _min_duration_euclid(robot: Robot, p0: Any, p1: Any) -> float:
    """Time to cover the Euclidean distance ``p0 -> p1`` at the slowest axis speed of the robot."""
    v, vz, _ = _speed_box(robot)
    d = math.sqrt(sum((float(b) - float(a)) ** 2 for a, b in zip(p0, p1, strict=True)))
    return d / min(v, vz) if vz is not None else d / v


def check_horizon(horizon: Any, scene: Scene, robot: Robot) -> float:
    """A valid horizon [s] for ``scene`` (None: :func:`default_horizon`).

    Raises
    ------
    ParameterError
        On ``horizon`` if it is not a positive finite number, or shorter than
        the time the robot needs from the start to the goal disc's nearest point.
    """
    if horizon is None:
        horizon = default_horizon(scene, robot)
    if isinstance(horizon, bool) or not isinstance(horizon, (int, float, np.floating)) or not (
        math.isfinite(horizon) and horizon > 0
    ):
        raise ParameterError("horizon", horizon, "must be a positive number of seconds")
    start = np.asarray(scene.start[: scene.dim], dtype=float)
    goal = np.asarray(scene.goal, dtype=float)
    gap = float(np.linalg.norm(goal - start))
    nearest = start + (goal - start) * (max(gap - float(scene.goal_radius), 0.0) / gap) if gap > 0 else start
    need = min_duration(robot, start, nearest)
    if need > horizon:
        raise ParameterError("horizon", horizon, f"is shorter than the {need:g} s the robot needs to reach the goal")
    return float(horizon)


def make_space_time_space(robot_space: Any, robot: Robot, horizon: float) -> Any:
    """``ob.SpaceTimeStateSpace(robot_space, euclidean_speed(robot), 0.0)`` with time bounds ``[0, horizon]``.

    Time weight 0: OMPL's distance is then the robot space's (the reference
    point's) distance for every pair a motion at ``vMax`` connects, infinite
    for the others; so ``PathGeometric.length()``, the path-length
    objective and Benchmark's ``solution length`` are the path's length in
    space, as on a static scene.
    """
    space = ob.SpaceTimeStateSpace(robot_space, euclidean_speed(robot), TIME_WEIGHT)
    space.setTimeBounds(0.0, float(horizon))
    # eps_ follows the time extent (OMPL's own SpaceTimeRRT calls it after setting the bounds).
    space.updateEpsilon()
    return space


def robot_component(state: Any) -> Any:
    """Component 0 of a space-time state: the robot's own state (a reference into ``state``)."""
    return state[0]


def state_time(state: Any) -> float:
    """The time [s] of a space-time state."""
    return float(state[_TIME].position)


def read_state(robot: Robot, state: Any) -> tuple[FloatArray, float]:
    """``(q, t)``: the robot's state vector and the time of a space-time state."""
    return robot.state_from_ompl(state[0]), float(state[_TIME].position)


def write_state(robot: Robot, q: Any, t: float, state: Any) -> None:
    """Write the robot state ``q`` and the time ``t`` [s] into a space-time state."""
    robot.state_to_ompl(np.asarray(q, dtype=float), state[0])
    state[_TIME].position = float(t)


class StateReader:
    """Reads states that OMPL hands to Python through a scratch copy of one's own.

    On the OMPL 2.0.1 wheel a Python wrapper of a state (or of a state's
    component, ``state[1]``) that outlives its C++ state makes nanobind hand
    that same wrapper, with its type, to Python for any later state at the
    same address: a callback's argument, ``path.getState(i)`` or a
    planner-data vertex then arrives as, e.g., a ``TimeState`` although it
    is a ``CompoundState`` (seen after a run had kept component wrappers;
    DEVELOPERS.md, "Moving scenes at the OMPL boundary"). ``space.copyState``
    takes any ``State`` wrapper and copies the C++ state by the space's own
    layout, so reading the copy is right whatever wrapper some other code
    kept alive.

    Parameters
    ----------
    space
        The space-time state space.
    n
        How many scratch states (one per state read at the same time).
    """

    def __init__(self, space: Any, n: int = 1) -> None:
        self.space = space
        # space.allocState(): Python owns it (si.allocState() would keep si,
        # which holds the callbacks that use this, alive: a cycle through C++).
        self.states = [space.allocState() for _ in range(n)]

    def __call__(self, state: Any, k: int = 0) -> Any:
        """A correctly typed copy of ``state`` (scratch ``k``, overwritten by the next call)."""
        own = self.states[k]
        self.space.copyState(own, state)
        return own

    def read(self, robot: Robot, state: Any) -> tuple[FloatArray, float]:
        """``(q, t)`` of any space-time state (:func:`read_state` of its copy)."""
        return read_state(robot, self(state))





def path_times(durations: Any) -> FloatArray:
    """The time of every state of a trajectory from its step durations (design rule: sequential sums from 0)."""
    return np.concatenate([[0.0], np.cumsum(np.asarray(durations, dtype=float))])


# ---------------------------------------------------------------- free at times


def timed_questions(scene: Scene) -> tuple[Any, Any]:
    """``(point_free(p, t), segment_free(p0, t0, p1, t1))`` for one point or step of ``scene``.

    The questions of :func:`cbf_ompl.geometry.timed.point_free_at` and
    ``segment_free_at``: free strictly above the floor at the time, the step
    straight in space and linear in time, split at the obstacles' knots,
    exact. Answered by the native scene's one-point ``point_free_at`` /
    ``segment_free_at`` (branch mv-core; about a thousand times cheaper than
    numpy per call) when it has them, the scene has no map (the native scene
    has no grid) and it agrees with the numpy reference on probes at every
    moving obstacle (:func:`_native_agrees`: a native scene built without the
    motions would answer for the obstacles at rest, which must never be
    taken); otherwise by :mod:`cbf_ompl.geometry.timed` itself.
    """
    from ..geometry import timed

    def point(p: Any, t: float) -> bool:
        return bool(timed.point_free_at(scene, np.asarray([p], dtype=float), float(t))[0])

    def segment(p0: Any, t0: float, p1: Any, t1: float) -> bool:
        a = np.asarray([p0], dtype=float)
        b = np.asarray([p1], dtype=float)
        return bool(timed.segment_free_at(scene, a, float(t0), b, float(t1))[0])

    native = scene.native_scene() if scene.map is None else None
    if native is None or not hasattr(native, "point_free_at") or not hasattr(native, "segment_free_at"):
        return point, segment
    if not _native_agrees(scene, native, point, segment):
        log.warning("the native scene's point_free_at disagrees with geometry.timed on %s: using timed", scene.name)
        return point, segment

    def native_point(p: Any, t: float) -> bool:
        return bool(native.point_free_at(tuple(p), float(t)))

    def native_segment(p0: Any, t0: float, p1: Any, t1: float) -> bool:
        return bool(native.segment_free_at(tuple(p0), float(t0), tuple(p1), float(t1)))

    return native_point, native_segment


def _native_agrees(scene: Scene, native: Any, point: Any, segment: Any) -> bool:
    """Whether the native one-point questions answer as geometry.timed at probes on every moving obstacle.

    Probes: each moving obstacle's centre where it is at its knot times, at
    1 s and at its last knot + 1 s and + 10 s (inside it, so not free, if the
    native scene has the motion), a wait of 0.5 s there, and the start at
    t = 0 (free).
    """
    start = tuple(float(v) for v in scene.start[: scene.dim])
    probes = [(start, 0.0)]
    for i, m in enumerate(scene.motions):
        if m is None:
            continue
        for t in (*(float(k) for k in m.times), 1.0, float(m.times[-1]) + 1.0, float(m.times[-1]) + 10.0):
            c = np.asarray(scene.obstacles[i].center, dtype=float) + m.offset(t)
            probes.append((tuple(float(v) for v in c), t))
    try:
        for p, t in probes:
            if bool(native.point_free_at(p, t)) != point(p, t):
                return False
            if bool(native.segment_free_at(p, t, p, t + 0.5)) != segment(p, t, p, t + 0.5):
                return False
    except Exception:  # noqa: BLE001 - another signature: the numpy reference answers instead
        log.debug("native point_free_at / segment_free_at not usable", exc_info=True)
        return False
    return True


#: Range of a stock planner in space-time, as a fraction of the robot space's
#: extent: OMPL's own default fraction (``MAX_MOTION_LENGTH_AS_SPACE_EXTENT_FRACTION``).
RANGE_FRACTION = 0.2


def configure_stock_planner(planner: Any, si: Any) -> None:
    """Give a stock planner on a space-time space a finite range (no-op on other spaces).

    ``ob.SpaceTimeStateSpace.getMaximumExtent()`` is infinite, so OMPL's
    default range (a fifth of it) is infinite too: every extension would go
    all the way to its sample. The range set is :data:`RANGE_FRACTION` of the
    robot space's extent, OMPL's default fraction of a static space. A range
    the user sets afterwards (``planner_params``) replaces it.
    """
    space = si.getStateSpace()
    if not is_space_time(space) or not hasattr(planner, "setRange"):
        return
    planner.setRange(RANGE_FRACTION * float(space.getSubspace(0).getMaximumExtent()))


def verify_at_times(scene: Scene, robot: Robot, states: Any, times: Any) -> tuple[int, int, float]:
    """``(unsafe states, unsafe segments, smallest barrier value)`` of a path at its own times.

    Every state's reference point must be free at its time
    (:func:`cbf_ompl.geometry.timed.point_free_at`) and every straight
    segment between consecutive states free at linearly interpolated times
    (``segment_free_at``, exact); the barrier minimum is taken at the states.

    Raises
    ------
    ParameterError
        On ``times`` if it is not one finite, non-decreasing time per state.
    """
    from ..geometry import timed

    q = np.asarray(states, dtype=float).reshape(-1, robot.state_dim)
    t = np.asarray(times, dtype=float).reshape(-1)
    if t.shape != (len(q),) or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0.0):
        raise ParameterError("times", t.shape, f"must be {len(q)} finite non-decreasing times, one per state")
    if len(q) == 0:
        return 0, 0, math.inf
    p = np.ascontiguousarray(robot.position(q), dtype=float)
    bad_states = int(np.count_nonzero(~timed.point_free_at(scene, p, t)))
    bad_segments = 0
    if len(q) > 1:
        bad_segments = int(np.count_nonzero(~timed.segment_free_at(scene, p[:-1], t[:-1], p[1:], t[1:])))
    dense_p, dense_t = _dense_at_times(p, t, _BARRIER_SPACING)
    return bad_states, bad_segments, float(np.min(timed.min_clearance_at(scene, dense_p, dense_t)))


# Spacing [m] of the points at which verify_at_times takes the barrier minimum (as plan's static one).
_BARRIER_SPACING = 0.01


def _dense_at_times(p: FloatArray, t: FloatArray, spacing: float) -> tuple[FloatArray, FloatArray]:
    """Points along the polyline ``p`` at most ``spacing`` apart with their linearly interpolated times."""
    if len(p) < 2:
        return p, t
    seg = np.diff(p, axis=0)
    counts = np.maximum(np.ceil(np.linalg.norm(seg, axis=1) / spacing).astype(np.int64), 1)
    idx = np.repeat(np.arange(len(seg)), counts)
    s = (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)) / np.repeat(counts, counts)
    points = np.vstack([p[idx] + s[:, None] * seg[idx], p[-1:]])
    times = np.concatenate([t[idx] + s * (t[idx + 1] - t[idx]), t[-1:]])
    return points, times
