r"""The native steering core behind :mod:`cbf_ompl.steering`.

:func:`native_core` builds the core's steering object (``Steerer<Robot>`` of
``cbf_ompl/native/src/steer/steering.hpp``) for a robot and a barrier set, or
returns None when the pair is not one the core implements; the steering
classes then keep the numpy reference path. The core runs

- the built-in robots (:class:`~cbf_ompl.robots.SingleIntegrator`,
  :class:`~cbf_ompl.robots.Unicycle`, :class:`~cbf_ompl.robots.DoubleIntegrator`;
  exactly these classes, not subclasses, whose methods may differ) in 2-D and
  3-D workspaces: the core class is picked by ``(robot.name,
  robot.workspace_dim)`` (:data:`NATIVE_ROBOTS`; ``SingleIntegratorSteering``
  in 2-D, ``SingleIntegrator3DSteering`` in 3-D, and so on),
- the barriers whose ``native_name`` is one of the core's shape slots
  (:data:`~cbf_ompl.geometry.shapes.SHAPE_SLOTS`: the registered shapes and
  the bounds' half-planes), each of exactly its shape's barrier class, in a
  plain :class:`~cbf_ompl.geometry.barriers.BarrierSet`,
- with an embedded QP backend: ``"daqp"``. The core solves the QP itself
  (closed forms over the input box, else its dense dual active-set solver,
  see DEVELOPERS.md); every other backend name (``proxqp``, ``quadprog``, ...)
  asks for that solver and stays on the reference path.

**Moving obstacles** (issue 25): the barriers' motions
(:func:`~cbf_ompl.geometry.native_scene.barrier_motions`) always reach the
core. Its ``explore`` / ``exact`` take ``t0`` (a float, or one start time per
pair; default 0.0) and ``safe_step`` takes ``t`` (default 0.0): the time of
the first state; state ``k`` of a trajectory is at
``((t0 + d_0) + d_1) + ... + d_{k-1}``, summed one duration at a time as the
core does (``np.cumsum(np.concatenate([[t0], durations]))``, which is
sequential; ``t0 + np.cumsum(durations)`` is not the same).

**A new robot** is one header in ``cbf_ompl/native/src/robots/`` (a template
on the workspace dimension), one ``bind_robot`` line per dimension in
``bind_steering.cpp``, one ``bind_planner`` line per dimension in
``bind_planner.cpp``, its planner in ``planning.native_loop._PLANNERS`` and one entry
per dimension in :data:`NATIVE_ROBOTS` here. **A new shape** needs nothing here: its barrier's
:meth:`~cbf_ompl.geometry.barriers.base.Barrier.native_rows` reach the core
as ``rows[native_name]`` (:func:`~cbf_ompl.geometry.native_scene.barrier_rows`), read by ``make_scene<D>``
(``bind_scene.hpp``) through the header's ``from_row``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..geometry.barriers import BarrierSet
from ..geometry.native_scene import barrier_motions, barrier_rows
from ..robots import DoubleIntegrator, Robot, SingleIntegrator, Unicycle
from . import _core

__all__ = [
    "EMBEDDED_BACKENDS",
    "NATIVE_ROBOTS",
    "exact_options",
    "native_core",
]

#: QP backend names the core serves with its own solver.
EMBEDDED_BACKENDS = frozenset({"daqp"})


def _single_integrator_params(r: SingleIntegrator) -> list[float]:
    return [r.v_max]


def _unicycle_params(r: Unicycle) -> list[float]:
    params = [r.v_min, r.v_max, r.omega_min, r.omega_max, r.lookahead, 1.0 if r.clf_mode == "paper" else 0.0]
    if r.workspace_dim == 3:
        params.append(r.vz_max)  # robot.params() order: the 3-D unicycle adds vz_max last
    return params


def _double_integrator_params(r: DoubleIntegrator) -> list[float]:
    P = r.clf_matrix
    return [r.a_max, r.v_max, float(P[0, 0]), float(P[0, 1]), float(P[1, 1])]


#: The robot classes the core implements: exactly these, not subclasses, whose methods may differ.
_BUILTIN_ROBOTS = (SingleIntegrator, Unicycle, DoubleIntegrator)

#: ``(robot.name, robot.workspace_dim)`` -> (core class, parameters in the order of the header's ``from_params``).
NATIVE_ROBOTS: dict[tuple[str, int], tuple[Any, Callable[[Any], list[float]]]] = {
    ("single-integrator", 2): (_core.SingleIntegratorSteering, _single_integrator_params),
    ("unicycle", 2): (_core.UnicycleSteering, _unicycle_params),
    ("double-integrator", 2): (_core.DoubleIntegratorSteering, _double_integrator_params),
    ("single-integrator", 3): (_core.SingleIntegrator3DSteering, _single_integrator_params),
    ("unicycle", 3): (_core.Unicycle3DSteering, _unicycle_params),
    ("double-integrator", 3): (_core.DoubleIntegrator3DSteering, _double_integrator_params),
}


def exact_options(exact: Any) -> Any:
    """The core's ``ExactOptions`` of an :class:`~cbf_ompl.steering.ExactSteering`, field by field."""
    o = _core.ExactOptions()
    o.max_steps = int(exact.max_steps)
    o.tolerance = float(exact.tolerance)
    o.stall_steps = int(exact.stall_steps)
    o.progress_window = int(exact.progress_window)
    o.connect = bool(exact.connect)
    o.connect_on_stall = bool(exact.connect_on_stall)
    o.track_plan = bool(exact.tracks_plan)
    o.filtered_connection = bool(exact.filtered_connection)
    return o


def native_core(
    robot: Robot,
    barriers: BarrierSet,
    *,
    backend: str,
    dt: float,
    alpha1: float,
    alpha2: float,
    margin: float,
    clf_rate: float,
    slack_weight: float,
    max_backtracks: int,
) -> Any | None:
    """The core's steering object for this robot, these barriers and settings, or None if unsupported."""
    if type(robot) not in _BUILTIN_ROBOTS or backend not in EMBEDDED_BACKENDS:
        return None
    entry = NATIVE_ROBOTS.get((robot.name, int(robot.workspace_dim)))
    if entry is None:
        return None
    rows = barrier_rows(barriers)
    if rows is None:
        return None
    cls, params = entry
    # A moving scene's barriers carry their motions: the core always gets them.
    return cls(
        params(robot),
        rows,
        motions=barrier_motions(barriers),
        dt=dt,
        alpha1=alpha1,
        alpha2=alpha2,
        margin=margin,
        clf_rate=clf_rate,
        slack_weight=slack_weight,
        max_backtracks=max_backtracks,
    )
