r"""The cross-entropy sampler in the native core, behind Adaptive CBF-RRT*'s native loop.

:class:`NativeCrossEntropy` wraps the core's ``CrossEntropy``
(``cbf_ompl/native/src/plan/cross_entropy.hpp``): the set :math:`\mathcal{G}`,
the weighted KDE of the elite trajectories, Algorithm 2's draws and the KL
check, ported step for step from the numpy estimator
(:class:`~cbf_ompl.planning.cross_entropy_estimator.CrossEntropyEstimator`,
which stays the reference and the tests' oracle). The core planner draws
every non-goal sample from it and adds each new goal leaf's path to it, so no
sample and no trajectory crosses into Python during a slice.

:func:`native_cross_entropy` makes one from the planner's own
:class:`~cbf_ompl.planning.cross_entropy.CrossEntropySampler` (its validated
parameters and its seed, drawn from OMPL's RNG), for the three modes
(``"persistent"``, ``"literal"``, ``"paper"``) and both divergences. A
sampler with a ``validity`` callback, one a user installed, or one that
already holds trajectories stays on the numpy path.

The record reads as the numpy sampler's: ``adaptations``, ``last_kl``,
``converged``, ``history`` (:class:`~cbf_ompl.planning.cross_entropy_estimator.Adaptation`
entries) and ``num_goal_trajectories``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..native import _core
from .cross_entropy import CrossEntropySampler, installed_samplers
from .cross_entropy_estimator import Adaptation, CrossEntropyEstimator

__all__ = [
    "NativeCrossEntropy",
    "core_options",
    "native_cross_entropy",
]

FloatArray = NDArray[np.float64]

_MODES = {
    "persistent": _core.CrossEntropyMode.persistent,
    "literal": _core.CrossEntropyMode.literal,
    "paper": _core.CrossEntropyMode.paper,
}
_KL = {"monte-carlo": _core.KlMethod.monte_carlo, "grid": _core.KlMethod.grid}


def core_options(est: CrossEntropyEstimator) -> Any:
    """The core's ``CrossEntropyOptions`` with the (already validated) parameters of numpy estimator ``est``."""
    o = _core.CrossEntropyOptions()
    o.low, o.high = est.low.tolist(), est.high.tolist()
    o.angle_indices = list(est.angle_indices)
    o.position_dim = est.position_dim
    o.rho = est.rho
    o.points_per_trajectory = est.points_per_trajectory
    o.bandwidth = est.bandwidth.tolist()
    o.n_v = est.n_v
    o.kl_threshold = est.kl_threshold
    o.kl_samples = est.kl_samples
    o.density_probability = est.density_probability
    o.mode = _MODES[est.mode]
    o.freeze = est.freeze
    o.kl_method = _KL[est.kl_method]
    o.kl_grid = est.kl_grid
    o.max_tries = est.max_tries
    o.history_arrays = est.history_arrays
    return o


class NativeCrossEntropy:
    """The core's cross-entropy sampler with the numpy sampler's record interface.

    Parameters
    ----------
    estimator
        The numpy estimator whose parameters it takes (it must hold no trajectory yet).
    seed
        Seed of the core generator behind every draw of the sampler.
    """

    def __init__(self, estimator: CrossEntropyEstimator, seed: int) -> None:
        self.core = _core.CrossEntropy(core_options(estimator), int(seed))
        #: The reading of Algorithm 2 (``"persistent"``, ``"literal"`` or ``"paper"``).
        self.mode: str = estimator.mode
        #: The divergence between successive estimates (``"monte-carlo"`` or ``"grid"``).
        self.kl_method: str = estimator.kl_method
        #: Whether the KL stop may freeze the estimate.
        self.freeze: bool = estimator.freeze
        #: Seed of the core generator.
        self.seed = int(seed)
        self._bandwidth = estimator.bandwidth.copy()
        self._history: list[Adaptation] = []

    # -------------------------------------------------------------- adaptation
    def add_goal_trajectory(self, states: ArrayLike, cost: float) -> None:
        r"""Add a trajectory :math:`\varphi_q` (``(L, state_dim)``) that reached the goal, with cost :math:`J`.

        The core planner adds its goal leaves itself; this is for the
        trajectories the shell finds (e.g. a shortcut best path).
        """
        self.core.add(np.ascontiguousarray(states, dtype=np.float64), float(cost))

    @property
    def num_goal_trajectories(self) -> int:
        r""":math:`|\mathcal{G}|`."""
        return int(self.core.num_goal_trajectories)

    @property
    def adaptations(self) -> int:
        """Number of density estimates made."""
        return int(self.core.adaptations)

    @property
    def last_kl(self) -> float | None:
        """KL divergence of the latest estimate from the previous one (None before the second)."""
        return self.core.last_kl

    @property
    def converged(self) -> bool:
        """The paper's ``optDensityFlag``: the estimate is frozen."""
        return bool(self.core.converged)

    @property
    def history(self) -> list[Adaptation]:
        """One :class:`~cbf_ompl.planning.cross_entropy_estimator.Adaptation` per estimate, oldest first."""
        if len(self._history) < self.core.adaptations:
            for points, weights, kl, size, gamma, elite in self.core.history()[len(self._history):]:
                self._history.append(
                    Adaptation(points, weights, self._bandwidth.copy(), kl, int(size), float(gamma), int(elite))
                )
        return list(self._history)

    @property
    def density_draws(self) -> int:
        """Samples drawn from the estimate so far (the rest were uniform)."""
        return int(self.core.density_draws)

    def density(self, points: ArrayLike) -> FloatArray:
        r"""Current :math:`\hat g` at ``(N, state_dim)`` points (zeros before the first estimate)."""
        x = np.ascontiguousarray(np.atleast_2d(np.asarray(points, dtype=np.float64)))
        if not self.core.has_estimate:
            return np.zeros(len(x))
        return np.exp(self.core.log_density(x))

    # -------------------------------------------------------------- sampling
    def sample_array(self, n: int) -> FloatArray:
        """``n`` samples as a ``(n, state_dim)`` array, drawn as the planner draws them (the same stream)."""
        return self.core.sample(int(n))[0]


def native_cross_entropy(sampler: Any, si: Any) -> NativeCrossEntropy | None:
    """A :class:`NativeCrossEntropy` for the planner's own ``sampler``, or None where it must stay numpy.

    None for any other sampler (a user's, or one installed on ``si`` with
    :func:`~cbf_ompl.planning.cross_entropy.install`: its owner reads it),
    for one with a ``validity`` callback (the core has none), and for one that
    already holds goal trajectories (a tree grown on the reference loop).
    """
    if isinstance(sampler, NativeCrossEntropy):
        return sampler
    if type(sampler) is not CrossEntropySampler or any(s is sampler for s in installed_samplers(si)):
        return None
    est = sampler.estimator
    if est.validity is not None or est.num_goal_trajectories > 0:
        return None
    return NativeCrossEntropy(est, sampler.seed)
