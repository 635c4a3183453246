r"""The reference point inside a state vector, for code that builds states (numpy only).

Barriers, the tree's neighbour queries and the cost see a robot only through
its reference point :meth:`~cbf_ompl.robots.Robot.position` (``(N, D)``,
``D = robot.workspace_dim``). Reading it needs nothing more. *Building* a
state around a point (the steering target pulled towards a sample, the goal
target, a goal sample) needs to know where the point sits in the state: the
search tree's contract (:mod:`cbf_ompl.planning.tree`, and the native core's
``Tree``, which indexes the first ``ref_dim`` components) is that it is the
leading ``D`` components. This module is the one place outside
:mod:`cbf_ompl.robots` that relies on it, and :func:`check_leading_position`
refuses a robot that breaks it before planning starts.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import ParameterError

__all__ = [
    "check_leading_position",
    "heading_to",
    "position_of",
    "sample_ball",
    "with_position",
]

FloatArray = NDArray[np.float64]


def position_of(robot: object, q: ArrayLike) -> FloatArray:
    """The reference point of one state ``q`` (``(n,)``), shape ``(D,)``."""
    return np.asarray(robot.position(np.asarray(q, dtype=float)[None, :])[0], dtype=float)  # type: ignore[attr-defined]


def with_position(robot: object, q: FloatArray, point: ArrayLike) -> FloatArray:
    """Write ``point`` (``D`` entries) as the reference point of state ``q`` in place; returns ``q``."""
    p = np.asarray(point, dtype=float).reshape(-1)
    dim = int(robot.workspace_dim)  # type: ignore[attr-defined]
    if p.shape != (dim,):
        raise ParameterError("point", p.tolist(), f"expected {dim} entries (the robot's workspace dimension)")
    q[:dim] = p
    return q


def heading_to(origin: ArrayLike, target: ArrayLike) -> float:
    """Yaw [rad] of the horizontal direction from ``origin`` to ``target`` (the first two axes)."""
    o = np.asarray(origin, dtype=float).reshape(-1)
    t = np.asarray(target, dtype=float).reshape(-1)
    return math.atan2(float(t[1] - o[1]), float(t[0] - o[0]))


def check_leading_position(robot: object) -> None:
    """Refuse a robot whose reference point is not its leading ``workspace_dim`` state components.

    Raises
    ------
    ParameterError
        On field ``"robot"`` (value: the class name), naming what differs.
    """
    n = int(robot.state_dim)  # type: ignore[attr-defined]
    dim = int(robot.workspace_dim)  # type: ignore[attr-defined]
    # Distinct, non-zero entries so that a permutation or a scaling shows.
    q = np.arange(1.0, n + 1.0)[None, :] * 0.25
    try:
        p = np.asarray(robot.position(q), dtype=float)  # type: ignore[attr-defined]
    except Exception as e:  # noqa: BLE001 - reported as the robot's fault
        raise ParameterError("robot", type(robot).__name__, f"position(q) failed on a (1, {n}) state: {e}") from None
    if p.shape != (1, dim) or not np.array_equal(p[0], q[0, :dim]):
        raise ParameterError(
            "robot",
            type(robot).__name__,
            f"position(q) must return the first workspace_dim = {dim} state components as a (N, {dim}) array "
            f"(the search tree indexes them); got shape {p.shape}",
        )


def sample_ball(rng: np.random.Generator, center: ArrayLike, radius: float) -> FloatArray:
    """A point uniform in the closed ball of ``radius`` around ``center`` (``D`` entries).

    In 2-D the draws are the planner's historic ones (radius by the square
    root, then the angle), so a seeded 2-D run grows the same tree; in higher
    dimensions a Gaussian direction and the radius ``r u^{1/D}``.
    """
    c = np.asarray(center, dtype=float).reshape(-1)
    if len(c) == 2:
        rad = radius * math.sqrt(rng.random())
        ang = rng.uniform(-math.pi, math.pi)
        return np.array([c[0] + rad * math.cos(ang), c[1] + rad * math.sin(ang)])
    rad = radius * rng.random() ** (1.0 / len(c))
    d = rng.standard_normal(len(c))
    norm = float(np.linalg.norm(d))
    while norm == 0.0:  # probability zero; redraw rather than divide by it
        d = rng.standard_normal(len(c))
        norm = float(np.linalg.norm(d))
    return c + (rad / norm) * d
