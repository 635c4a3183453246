r"""Adaptive sampling with the cross-entropy method (the paper's §VI, Algorithm 2): the OMPL edge.

Adaptive CBF-RRT* collects the trajectories that reach the goal in a set
:math:`\mathcal{G}` (each with its states :math:`\varphi_q` and cost
:math:`J(\varphi)`) and periodically replaces the sampling density by a
weighted Gaussian kernel density estimate (WGKDE) of the *elite*
trajectories. The work is split in layers:

* a pure-numpy core: :class:`~cbf_ompl.planning.density.CrossEntropyDensity`
  (one WGKDE, :mod:`cbf_ompl.planning.density`), the divergence and stop
  (:mod:`cbf_ompl.planning.kl`), and
  :class:`~cbf_ompl.planning.cross_entropy_estimator.CrossEntropyEstimator`
  (the set :math:`\mathcal{G}`, the elite selection, re-estimation, the
  history and Algorithm 2's sampling rule,
  :mod:`cbf_ompl.planning.cross_entropy_estimator`);
* the OMPL edge, this module: :class:`CrossEntropySampler`, an
  ``ob.ValidStateSampler`` usable by our planner (through the numpy fast path
  :meth:`CrossEntropySampler.sample_array`) and by OMPL's own planners that
  draw valid states (PRM, PRM*) through :func:`install`.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ompl import base as ob
from ompl import util as ou

from ..exceptions import ParameterError
from ..ompl_edge.space_checks import space_real_bounds
from ..robots.base import Robot
from .state_io import PlannerStateIO
from .cross_entropy_estimator import Adaptation, CrossEntropyEstimator, Validity
from .density import wrap_angles

__all__ = [
    "CrossEntropySampler",
    "install",
    "installed_samplers",
    "space_bounds",
]

FloatArray = NDArray[np.float64]


def space_bounds(space: Any, robot: Robot) -> tuple[FloatArray, FloatArray]:
    """Per-component bounds ``(low, high)`` of a robot's OMPL state space.

    The non-angular components take the space's ``RealVectorBounds`` in
    order (SE2: x, y; RealVector: all; the double integrator's compound:
    position, velocity); angular ones are ``[-pi, pi)``.
    """
    real = space_real_bounds(space)
    lo, hi = real if real is not None else ([], [])
    n = robot.state_dim
    ang = set(robot.angle_indices)
    if len(lo) != n - len(ang):
        raise ParameterError(
            "robot", type(robot).__name__,
            f"state space has {len(lo)} bounded components, expected {n - len(ang)}",
        )
    low, high = np.empty(n), np.empty(n)
    k = 0
    for i in range(n):
        if i in ang:
            low[i], high[i] = -math.pi, math.pi
        else:
            low[i], high[i] = lo[k], hi[k]
            k += 1
    return low, high


class CrossEntropySampler(ob.ValidStateSampler):
    r"""OMPL valid-state sampler with cross-entropy adaptation (Algorithm 2).

    Parameters
    ----------
    si
        The ``SpaceInformation``; its state space must be ``robot.make_state_space(...)``.
    robot
        Converts between state vectors and OMPL states.
    seed
        Seed of the numpy generator behind every draw. None draws one from
        OMPL's RNG (``ou.RNG().uniformInt(0, 2**31 - 2)``), so
        ``ou.RNG.setSeed`` makes the whole run reproducible.
    rho
        Elite quantile :math:`\varrho \in (0, 1]`, default 0.1 (Rubinstein's [0.01, 0.1]).
    points_per_trajectory
        :math:`e`, configurations taken from each elite trajectory, default 20.
    bandwidth
        Kernel :math:`\sigma`: one positive number for every component
        (default 0.5: metres, radians, m/s) or one per component.
    n_v
        Re-estimate after this many new goal trajectories, default 5.
    kl_threshold
        Freeze the estimate when the KL divergence falls below this, default 0.1.
    kl_samples
        :math:`M`, Monte-Carlo draws of the KL estimate, default 500.
    density_probability
        Probability of sampling the estimate when one exists (``"persistent"``), default 0.5.
    mode
        ``"persistent"`` (default), ``"literal"`` or ``"paper"``; see :mod:`cbf_ompl.planning.cross_entropy_estimator`.
    validity
        Optional batched test ``(N, n) -> (N,)`` bool (e.g. free positions,
        ``lambda q: scene.is_free(robot.position(q))``); rejected draws are redrawn.
    max_tries
        Redraw rounds for out-of-bounds or invalid draws, default 20.
    freeze
        Whether the KL test may freeze the estimate (the paper's
        ``optDensityFlag``), default True; False keeps re-estimating every
        ``n_v`` goal trajectories for the whole run (see :mod:`cbf_ompl.planning.kl`).
    kl_method
        ``"monte-carlo"`` (default): :math:`D_{KL}(\hat g_{new}\|\hat g_{old})`
        from ``kl_samples`` draws; ``"grid"``: :func:`~cbf_ompl.planning.kl.grid_kl` on a
        ``kl_grid`` x ``kl_grid`` grid over the position bounds, the
        authors' code's measure (the paper names neither).
    kl_grid
        Grid points per axis of the ``"grid"`` divergence, default 40.
    check_ompl_validity
        Whether :meth:`sample`/:meth:`sampleNear` also require
        ``si.isValid`` (the ``ValidStateSampler`` contract that PRM relies
        on), retried up to ``getNrAttempts()`` times; default True. Skipped
        while the ``si`` has no validity checker.

    Attributes
    ----------
    estimator : CrossEntropyEstimator
        The numpy core (the estimate, history, bounds).
    ompl_calls : int
        Calls of :meth:`sample` and :meth:`sampleNear` so far.
    """

    def __init__(
        self,
        si: Any,
        robot: Robot,
        *,
        seed: int | None = None,
        rho: float = 0.1,
        points_per_trajectory: int = 20,
        bandwidth: float | Sequence[float] = 0.5,
        n_v: int = 5,
        kl_threshold: float = 0.1,
        kl_samples: int = 500,
        density_probability: float = 0.5,
        mode: str = "persistent",
        validity: Validity | None = None,
        max_tries: int = 20,
        check_ompl_validity: bool = True,
        freeze: bool = True,
        kl_method: str = "monte-carlo",
        kl_grid: int = 40,
    ) -> None:
        super().__init__(si)
        self.si_ = si  # the C++ protected si_ is not reachable from Python
        self.setName("CrossEntropySampler")
        self.robot = robot
        if seed is None:
            seed = ou.RNG().uniformInt(0, 2**31 - 2)
        elif isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ParameterError("seed", seed, "must be a non-negative integer or None")
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self._state_io = PlannerStateIO(si, robot)
        space = si.getStateSpace()
        low, high = space_bounds(space.getSpaceComponent() if self._state_io.space_time else space, robot)
        self.estimator = CrossEntropyEstimator(
            low, high, robot.angle_indices, self.rng,
            rho=rho, points_per_trajectory=points_per_trajectory, bandwidth=bandwidth, n_v=n_v,
            kl_threshold=kl_threshold, kl_samples=kl_samples, density_probability=density_probability,
            mode=mode, validity=validity, max_tries=max_tries, freeze=freeze,
            kl_method=kl_method, kl_grid=kl_grid, position_dim=robot.workspace_dim,
        )
        self.check_ompl_validity = bool(check_ompl_validity)
        #: Calls of :meth:`sample` and :meth:`sampleNear` (e.g. by PRM).
        self.ompl_calls = 0

    # -------------------------------------------------------------- adaptation
    def add_goal_trajectory(self, states: ArrayLike, cost: float) -> None:
        r"""Add a trajectory :math:`\varphi_q` (``(L, state_dim)``) that reached the goal, with cost :math:`J`."""
        self.estimator.add(states, cost)

    @property
    def num_goal_trajectories(self) -> int:
        r""":math:`|\mathcal{G}|`."""
        return self.estimator.num_goal_trajectories

    @property
    def adaptations(self) -> int:
        """Number of density estimates made."""
        return self.estimator.adaptations

    @property
    def last_kl(self) -> float | None:
        """KL divergence of the latest estimate from the previous one (None before the second)."""
        return self.estimator.last_kl

    @property
    def converged(self) -> bool:
        """The paper's ``optDensityFlag``: the estimate is frozen."""
        return self.estimator.converged

    @property
    def history(self) -> list[Adaptation]:
        """One :class:`~cbf_ompl.planning.cross_entropy_estimator.Adaptation` per estimate, oldest first."""
        return self.estimator.history

    def density(self, points: ArrayLike) -> FloatArray:
        r"""Current :math:`\hat g` at ``(N, state_dim)`` points (zeros before the first estimate)."""
        return self.estimator.density(points)

    # -------------------------------------------------------------- sampling
    def sample_array(self, n: int) -> FloatArray:
        """``n`` samples as a ``(n, state_dim)`` array: the fast path (no OMPL states, no ``si.isValid``)."""
        return self.estimator.sample(n)[0]

    def _ompl_valid(self, state: Any) -> bool:
        if not self.check_ompl_validity or self.si_.getStateValidityChecker() is None:
            return True
        return bool(self.si_.isValid(state))

    def _write(self, q: FloatArray, state: Any) -> bool:
        self._state_io.write(q, state)
        ok = self.estimator.validity is None or bool(np.asarray(self.estimator.validity(q[None, :])).reshape(-1)[0])
        return ok and self._ompl_valid(state)

    def sample(self, state: Any) -> bool:
        """Write one sample into ``state``; True if it is valid."""
        self.ompl_calls += 1
        for _ in range(max(1, self.getNrAttempts())):
            q = self.estimator.sample(1)[0][0]
            if self._write(q, state):
                return True
        return False

    def sampleNear(self, state: Any, near: Any, distance: float) -> bool:
        """Write a sample within ``distance`` of ``near`` (OMPL's metric) into ``state``; True if valid.

        Draws are uniform in the Euclidean ball of radius ``distance`` in state
        coordinates; if the space's own metric (e.g. SE2's weighted sum) puts
        one farther than ``distance``, its offset is scaled down to lie on
        the boundary (both metrics are homogeneous in the offset).
        """
        self.ompl_calls += 1
        c = self._state_io.read(near)
        est = self.estimator
        for _ in range(max(1, self.getNrAttempts())):
            q = est.sample_near(c, distance, 1)[0]
            self._state_io.write(q, state)
            dist = self.si_.distance(near, state)
            if dist > distance > 0.0:
                delta = q - c
                if est.angle_indices:
                    ang = list(est.angle_indices)
                    delta[ang] = wrap_angles(delta[ang])
                q = c + delta * (distance / dist) * (1.0 - 1e-12)
                if est.angle_indices:
                    q[ang] = wrap_angles(q[ang])
                q = np.clip(q, est.low, est.high)
            if self._write(q, state):
                return True
        return False


# ---------------------------------------------------------------- install
class _Allocator:
    """Allocator passed to OMPL; remembers (weakly) the samplers it made."""

    def __init__(self, robot: Robot, params: dict[str, Any]) -> None:
        self.robot = robot
        self.params = params
        # Weak, so that the registry below does not keep samplers (and,
        # through them, their SpaceInformation) alive: OMPL's shared_ptr owns them.
        self.samplers: weakref.WeakSet[CrossEntropySampler] = weakref.WeakSet()

    def __call__(self, si: Any) -> CrossEntropySampler:
        sampler = CrossEntropySampler(si, self.robot, **self.params)
        self.samplers.add(sampler)
        return sampler


# Keeps each installed allocator alive and reachable, keyed by the
# SpaceInformation's id (a second install on the same si replaces it). Ids can
# be reused after an si dies, so installed_samplers also checks identity.
_INSTALLED: dict[int, _Allocator] = {}


def install(si: Any, robot: Robot, **params: Any) -> None:
    """Make ``si.allocValidStateSampler()`` return a :class:`CrossEntropySampler`.

    Used by OMPL planners that draw valid states (PRM, PRM*; RRT-family
    planners use ``allocStateSampler`` and ignore it). Each allocation makes a
    new sampler with ``params``; :func:`installed_samplers` lists them, e.g.
    to feed goal trajectories to the one a planner allocated in ``setup``.

    Raises
    ------
    ParameterError
        If ``params`` are invalid (checked once here, before OMPL sees them).
    """
    probe = dict(params)
    if probe.get("seed") is None:
        # A fixed seed for the probe, so validation does not consume a draw
        # of OMPL's RNG and shift the seeds of the samplers OMPL allocates.
        probe["seed"] = 0
    CrossEntropySampler(si, robot, **probe)  # validate eagerly, not inside a C++ call
    alloc = _Allocator(robot, dict(params))
    _INSTALLED[id(si)] = alloc
    si.setValidStateSamplerAllocator(alloc)


def installed_samplers(si: Any) -> list[CrossEntropySampler]:
    """The samplers the allocator :func:`install` put on ``si`` has made so far."""
    alloc = _INSTALLED.get(id(si))
    if alloc is None:
        return []
    return [x for x in list(alloc.samplers) if x.si_ is si]
