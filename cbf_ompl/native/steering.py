r"""The native steering core behind :mod:`cbf_ompl.steering`.

:func:`native_core` builds the core's steering object (``Steerer<Robot>`` of
``cbf_ompl/native/src/steer/steering.hpp``) for a robot and a barrier set, or
returns None when the pair is not one the core implements; the steering
classes then keep the numpy reference path. The core runs

- the built-in robots (:class:`~cbf_ompl.robots.SingleIntegrator`,
  :class:`~cbf_ompl.robots.Unicycle`, :class:`~cbf_ompl.robots.DoubleIntegrator`;
  exactly these classes, not subclasses, whose methods may differ),
- the built-in barriers (:class:`~cbf_ompl.geometry.barriers.EllipseBarrier`,
  :class:`~cbf_ompl.geometry.barriers.HalfPlaneBarrier`) in a plain
  :class:`~cbf_ompl.geometry.barriers.BarrierSet`,
- with an embedded QP backend: ``"daqp"``. The core solves the QP itself
  (closed forms over the input box, else its dense dual active-set solver,
  see DEVELOPERS.md); every other backend name (``proxqp``, ``quadprog``, ...)
  asks for that solver and stays on the reference path.

**A new robot** is one header in ``cbf_ompl/native/src/robots/``, one
``bind_robot`` line in ``bind_steering.cpp`` and one entry in
:data:`NATIVE_ROBOTS` here. **A new shape** is one header in
``cbf_ompl/native/src/shapes/``, one entry in ``BuiltinScene`` and its arrays
in :func:`_barrier_arrays`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..geometry.barriers import BarrierSet, EllipseBarrier, HalfPlaneBarrier
from ..robots import DoubleIntegrator, Robot, SingleIntegrator, Unicycle
from . import _core

__all__ = [
    "EMBEDDED_BACKENDS",
    "NATIVE_ROBOTS",
    "native_core",
]

#: QP backend names the core serves with its own solver.
EMBEDDED_BACKENDS = frozenset({"daqp"})


def _unicycle_params(r: Unicycle) -> list[float]:
    return [r.v_min, r.v_max, r.omega_min, r.omega_max, r.lookahead, 1.0 if r.clf_mode == "paper" else 0.0]


def _double_integrator_params(r: DoubleIntegrator) -> list[float]:
    P = r.clf_matrix
    return [r.a_max, r.v_max, float(P[0, 0]), float(P[0, 1]), float(P[1, 1])]


#: Robot class -> (core class, parameters in the order of the header's ``from_params``).
NATIVE_ROBOTS: dict[type[Robot], tuple[Any, Callable[[Any], list[float]]]] = {
    SingleIntegrator: (_core.SingleIntegratorSteering, lambda r: [r.v_max]),
    Unicycle: (_core.UnicycleSteering, _unicycle_params),
    DoubleIntegrator: (_core.DoubleIntegratorSteering, _double_integrator_params),
}


def _barrier_arrays(barriers: BarrierSet) -> dict[str, np.ndarray] | None:
    """The barriers as the core reads them, or None if one is not a built-in shape."""
    if type(barriers) is not BarrierSet:
        return None
    centers, mats, lmin, lmax, normals, offsets = [], [], [], [], [], []
    for b in barriers.barriers:
        if type(b) is EllipseBarrier:
            centers.append(b.centers)
            mats.append(b.E)
            lmin.append(1.0 / b.semi_axes.max(axis=1) ** 2)
            lmax.append(b.lambda_max)
        elif type(b) is HalfPlaneBarrier:
            normals.append(b.normals)
            offsets.append(b.offsets)
        else:
            return None

    def cat(parts: list[np.ndarray], shape: tuple[int, ...]) -> np.ndarray:
        out = np.concatenate(parts) if parts else np.zeros(shape)
        return np.ascontiguousarray(out, dtype=float)

    return {
        "centers": cat(centers, (0, 2)),
        "E": cat(mats, (0, 2, 2)),
        "lambda_min": cat(lmin, (0,)),
        "lambda_max": cat(lmax, (0,)),
        "normals": cat(normals, (0, 2)),
        "offsets": cat(offsets, (0,)),
    }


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
    entry = NATIVE_ROBOTS.get(type(robot))
    # The bound cores are the 2-D robots; a 3-D robot keeps the numpy reference path.
    if entry is None or backend not in EMBEDDED_BACKENDS or robot.workspace_dim != 2:
        return None
    arrays = _barrier_arrays(barriers)
    if arrays is None:
        return None
    cls, params = entry
    return cls(
        params(robot),
        **arrays,
        dt=dt,
        alpha1=alpha1,
        alpha2=alpha2,
        margin=margin,
        clf_rate=clf_rate,
        slack_weight=slack_weight,
        max_backtracks=max_backtracks,
    )
