r"""The set of goal trajectories and the adaptive density of the cross-entropy sampler (pure numpy).

:class:`CrossEntropyEstimator` holds the set :math:`\mathcal{G}` of
trajectories that reached the goal, selects the elite ones, re-estimates the
density (:class:`~cbf_ompl.planning.density.CrossEntropyDensity`), applies
the KL stop (:mod:`cbf_ompl.planning.kl`), keeps the history, and draws the
samples following one reading of the paper's Algorithm 2.

Elite set. With costs :math:`J_1, \dots, J_{|\mathcal{G}|}`, the threshold
:math:`\gamma` is the :math:`\varrho`-quantile of the costs taken as an
*observed* cost (the inverted-CDF quantile: the smallest :math:`J_k` with
:math:`\#\{J \le J_k\} \ge \varrho |\mathcal{G}|`), and the elite set is
:math:`\mathfrak{E} = \{\varphi : J(\varphi) \le \gamma\}`. Because
:math:`\gamma` is itself a cost, :math:`\mathfrak{E}` always holds at least
the cheapest trajectory, which matters with few trajectories (with
:math:`\varrho = 0.1` and five trajectories only the best one is elite).

Truncation. Draws outside the state-space bounds (or rejected by the optional
validity callback) are *redrawn*, up to ``max_tries`` rounds, so the
samples follow :math:`\hat g` truncated to the bounds; the few that still fail
are clipped into the bounds (bounds are never violated).

Algorithm 2 and ``mode``
------------------------
Read literally, Algorithm 2 re-estimates and returns a sample of
:math:`\hat g` only on calls where :math:`|\mathcal{G}| \bmod n_v = 0`, and a
uniform sample otherwise, so before convergence the density is sampled
almost never. Two readings are provided:

``mode="persistent"`` (default)
    The estimate is recomputed when :math:`|\mathcal{G}|` has grown by
    :math:`n_v` since the last estimate (the first time at
    :math:`|\mathcal{G}| = n_v`), eagerly in :meth:`~CrossEntropyEstimator.add`.
    Whenever an estimate exists, each sample comes from it with probability
    ``density_probability`` and is uniform otherwise -- also after
    convergence, so that the uniform share keeps the planner
    probabilistically complete.
``mode="literal"``
    Before convergence, the first sample call after :math:`|\mathcal{G}|`
    reaches a new multiple of :math:`n_v` re-estimates and returns a sample of
    the new estimate; every other call is uniform. (Re-estimating on *every*
    call with :math:`|\mathcal{G}| \bmod n_v = 0`, as the listing could also be
    read, would compare an estimate with itself, get KL = 0 and converge at
    once.) After convergence every sample comes from the frozen estimate
    (as the authors' code does, ``UpSampling_andSample``); the printed
    Algorithm 2 keeps the :math:`u \le 0.5` test there, so this mode is *not*
    the paper's; ``density_probability`` is not used.
``mode="paper"``
    Algorithm 2 as printed (the ``paper`` preset of
    :class:`~cbf_ompl.planning.planner.CBFRRTstar`): draw :math:`u \sim U(0, 1)`; if
    :math:`u \le` ``density_probability`` (0.5 in the paper) and
    :math:`\mathcal{G} \ne \emptyset`, sample the frozen estimate after
    the stop, or before it, when :math:`|\mathcal{G}| \bmod n_v = 0`,
    re-estimate (once per value of :math:`|\mathcal{G}|`, see
    :meth:`CrossEntropyEstimator._paper_choice`) and sample the new
    estimate; every other sample is uniform. The KL stop always freezes.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import ParameterError
from .density import CrossEntropyDensity, discretize_trajectory, kde_weights, wrap_angles
from .kl import KL_METHODS, divergence

__all__ = [
    "Adaptation",
    "CrossEntropyEstimator",
    "MODES",
    "Validity",
    "elite_indices",
]

_log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
#: A batched validity test: states ``(N, n)`` -> ``(N,)`` booleans.
Validity = Callable[[FloatArray], ArrayLike]

#: Accepted values of the ``mode`` parameter.
MODES: tuple[str, ...] = ("literal", "paper", "persistent")


def _check_number(field: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(field, value, "must be a real number")
    out = float(value)
    if not math.isfinite(out):
        raise ParameterError(field, value, "must be finite")
    return out


def _check_int(field: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ParameterError(field, value, "must be an integer")
    if int(value) < minimum:
        raise ParameterError(field, value, f"must be >= {minimum}")
    return int(value)


def elite_indices(costs: ArrayLike, rho: float) -> NDArray[np.int64]:
    r"""Indices of the elite trajectories, :math:`J \le \gamma`.

    Parameters
    ----------
    costs
        ``(K,)`` trajectory costs, ``K >= 1``.
    rho
        Quantile level :math:`\varrho \in (0, 1]`.

    Returns
    -------
    ndarray
        Sorted indices of the costs at or below :math:`\gamma`, the
        inverted-CDF :math:`\varrho`-quantile (an observed cost), so never empty.
    """
    c = np.asarray(costs, dtype=float).reshape(-1)
    if c.size == 0:
        raise ParameterError("costs", [], "need at least one trajectory")
    gamma = np.quantile(c, rho, method="inverted_cdf")
    return np.flatnonzero(c <= gamma)


@dataclass(frozen=True)
class Adaptation:
    """One re-estimation, recorded for plotting.

    Attributes
    ----------
    points, weights
        Elite configurations ``(m, n)`` and their weights ``(m,)``; empty
        (``m = 0``) past the estimator's ``history_arrays`` first estimates.
    bandwidth
        ``(n,)`` kernel bandwidth.
    kl
        KL divergence from the previous estimate (None for the first one, and
        for the estimates whose diagnostic KL was skipped without the freeze).
    num_goal_trajectories
        :math:`|\\mathcal{G}|` when the estimate was made.
    gamma
        The elite cost threshold.
    num_elite
        Number of elite trajectories.
    """

    points: FloatArray
    weights: FloatArray
    bandwidth: FloatArray
    kl: float | None
    num_goal_trajectories: int
    gamma: float
    num_elite: int


class CrossEntropyEstimator:
    """The set of goal trajectories and the adaptive density (pure numpy).

    Parameters
    ----------
    low, high
        ``(n,)`` state bounds; angular components should be ``-pi, pi``.
    angle_indices
        Angular components (wrapped into ``[-pi, pi)``).
    rng
        The generator every random draw uses.
    rho, points_per_trajectory, bandwidth, n_v, kl_threshold, kl_samples, density_probability, mode, validity, max_tries, freeze, kl_method, kl_grid
        See :class:`CrossEntropySampler`.
    history_arrays
        :attr:`history` keeps the elite points and weights of the first
        ``history_arrays`` estimates (default 10; the adaptation figure shows
        the first six); later entries keep their scalars (KL, :math:`|\\mathcal{G}|`,
        threshold, elite count) with empty arrays. Without the freeze the
        estimates go on for the whole run and the elite set grows with
        :math:`|\\mathcal{G}|`, so keeping every array would hold
        :math:`O(|\\mathcal{G}|^2)` points.
    """

    def __init__(
        self,
        low: ArrayLike,
        high: ArrayLike,
        angle_indices: Sequence[int],
        rng: np.random.Generator,
        *,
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
        freeze: bool = True,
        history_arrays: int = 10,
        kl_method: str = "monte-carlo",
        kl_grid: int = 40,
        position_dim: int = 2,
    ) -> None:
        self.low: FloatArray = np.asarray(low, dtype=float).reshape(-1)
        self.high: FloatArray = np.asarray(high, dtype=float).reshape(-1)
        n = self.low.size
        if self.high.shape != (n,) or not np.all(self.low < self.high):
            raise ParameterError(
                "bounds", [self.low.tolist(), self.high.tolist()], "need low < high in every dimension"
            )
        self.dim = n
        self.angle_indices: tuple[int, ...] = tuple(int(i) for i in angle_indices)
        self.rng = rng
        self.rho = _check_number("rho", rho)
        if not 0.0 < self.rho <= 1.0:
            raise ParameterError("rho", rho, "must lie in (0, 1]")
        self.points_per_trajectory = _check_int("points_per_trajectory", points_per_trajectory, 1)
        self.bandwidth = self._check_bandwidth(bandwidth, n)
        self.n_v = _check_int("n_v", n_v, 1)
        self.kl_threshold = _check_number("kl_threshold", kl_threshold)
        if self.kl_threshold <= 0.0:
            raise ParameterError("kl_threshold", kl_threshold, "must be positive")
        self.kl_samples = _check_int("kl_samples", kl_samples, 1)
        self.density_probability = _check_number("density_probability", density_probability)
        if not 0.0 <= self.density_probability <= 1.0:
            raise ParameterError("density_probability", density_probability, "must lie in [0, 1]")
        if mode not in MODES:
            raise ParameterError("mode", mode, f"must be one of {', '.join(MODES)}")
        self.mode = mode
        if validity is not None and not callable(validity):
            raise ParameterError("validity", validity, "must be a callable (N, n) -> (N,) bool, or None")
        self.validity = validity
        self.max_tries = _check_int("max_tries", max_tries, 1)
        self.history_arrays = _check_int("history_arrays", history_arrays, 0)
        if not isinstance(freeze, (bool, np.bool_)):
            raise ParameterError("freeze", freeze, "must be True or False")
        self.freeze = bool(freeze)
        if kl_method not in KL_METHODS:
            raise ParameterError("kl_method", kl_method, f"must be one of {', '.join(KL_METHODS)}")
        self.kl_method = kl_method
        self.kl_grid = _check_int("kl_grid", kl_grid, 2)
        self.position_dim = _check_int("position_dim", position_dim, 1)
        if self.position_dim > n:
            raise ParameterError("position_dim", position_dim, f"must be at most the state dimension {n}")

        self._trajectories: list[FloatArray] = []  # discretised, (e, n) each
        self._costs: list[float] = []
        self.estimate: CrossEntropyDensity | None = None
        self.history: list[Adaptation] = []
        self.converged = False
        self.last_kl: float | None = None
        self._estimated_at = 0  # |G| at the last estimate
        self._pending = False  # literal mode: a re-estimate is due on the next sample call

    @staticmethod
    def _check_bandwidth(bandwidth: Any, n: int) -> FloatArray:
        arr = np.asarray(bandwidth, dtype=float) if not isinstance(bandwidth, bool) else None
        if arr is None or arr.ndim > 1 or (arr.ndim == 1 and arr.size != n):
            raise ParameterError("bandwidth", bandwidth, f"must be a positive number or {n} positive numbers")
        arr = np.broadcast_to(arr, (n,)).astype(float)
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
            raise ParameterError("bandwidth", bandwidth, "must be positive and finite")
        return arr

    # -------------------------------------------------------------- state
    @property
    def num_goal_trajectories(self) -> int:
        r""":math:`|\mathcal{G}|`."""
        return len(self._costs)

    @property
    def adaptations(self) -> int:
        """Number of estimates made so far."""
        return len(self.history)

    def add(self, states: ArrayLike, cost: float) -> bool:
        """Add a goal trajectory ``(L, n)`` with cost ``cost >= 0``; True if it triggered a re-estimate."""
        q = np.asarray(states, dtype=float)
        if q.ndim != 2 or q.shape[0] < 1 or q.shape[1] != self.dim:
            raise ParameterError("states", q.shape, f"must be an (L, {self.dim}) array with L >= 1")
        if not np.all(np.isfinite(q)):
            raise ParameterError("states", "non-finite", "must be finite")
        c = _check_number("cost", cost)
        if c < 0.0:
            raise ParameterError("cost", cost, "must be non-negative")
        self._trajectories.append(discretize_trajectory(q, self.points_per_trajectory, self.angle_indices, self.position_dim))
        self._costs.append(c)
        if self.converged:
            # Frozen (optDensityFlag): the trajectory is counted, the estimate stays.
            return False
        due = self.num_goal_trajectories - self._estimated_at >= self.n_v
        if not due:
            return False
        if self.mode == "persistent":
            self._reestimate()
            return True
        if self.mode == "paper":
            # Algorithm 2 estimates inside Sample, when |G| mod n_v = 0.
            return False
        # Literal: |G| just reached a multiple of n_v; Algorithm 2 estimates on the next Sample call.
        self._pending = self.num_goal_trajectories % self.n_v == 0 or self._pending
        return False

    def _reestimate(self) -> CrossEntropyDensity:
        costs = np.asarray(self._costs)
        elite = elite_indices(costs, self.rho)
        points = np.concatenate([self._trajectories[i] for i in elite])
        point_costs = np.repeat(costs[elite], self.points_per_trajectory)
        new = CrossEntropyDensity(points, kde_weights(point_costs), self.bandwidth, self.angle_indices)
        kl = None
        if self.estimate is not None:
            kl = divergence(
                self.estimate, new, len(self.history), self.rng,
                method=self.kl_method, samples=self.kl_samples, grid=self.kl_grid,
                low=self.low, high=self.high, freeze=self.freeze, position_dim=self.position_dim,
            )
        self.estimate = new
        if kl is not None:
            self.last_kl = kl
        self._estimated_at = self.num_goal_trajectories
        self._pending = False
        gamma = float(costs[elite].max())
        if len(self.history) < self.history_arrays:
            kept_points, kept_weights = points, new.weights
        else:
            kept_points, kept_weights = np.empty((0, self.dim)), np.empty(0)
        self.history.append(
            Adaptation(
                kept_points, kept_weights, self.bandwidth.copy(), kl, self.num_goal_trajectories, gamma, len(elite)
            )
        )
        if self.freeze and kl is not None and kl < self.kl_threshold:
            self.converged = True
        _log.debug(
            "CE estimate %d: |G|=%d, %d elite (gamma=%.4g), KL=%s, converged=%s",
            self.adaptations, self.num_goal_trajectories, len(elite), gamma,
            "n/a" if kl is None else f"{kl:.4g}", self.converged,
        )
        return new

    # -------------------------------------------------------------- sampling
    def density(self, points: ArrayLike) -> FloatArray:
        r"""Current :math:`\hat g` at ``(N, n)`` points; zeros while no estimate exists."""
        x = np.atleast_2d(np.asarray(points, dtype=float))
        if self.estimate is None:
            return np.zeros(len(x))
        return self.estimate.density(x)

    def in_bounds(self, x: FloatArray) -> BoolArray:
        """Rows of ``x`` inside the bounds."""
        return np.all((x >= self.low) & (x <= self.high), axis=1)

    def _accept(self, x: FloatArray) -> BoolArray:
        ok = self.in_bounds(x)
        if self.validity is not None and ok.any():
            ok[ok] = np.asarray(self.validity(x[ok]), dtype=bool).reshape(-1)
        return ok

    def uniform(self, n: int) -> FloatArray:
        r"""``n`` uniform draws in the bounds (angles in :math:`[-\pi, \pi)`), screened by ``validity``."""
        return self._screened(n, lambda k: self.rng.uniform(self.low, self.high, size=(k, self.dim)))

    def from_density(self, n: int) -> FloatArray:
        """``n`` draws of the current estimate truncated to the bounds, screened by ``validity``."""
        assert self.estimate is not None
        est = self.estimate
        return self._screened(n, lambda k: est.draw(self.rng, k))

    def _screened(self, n: int, draw: Callable[[int], FloatArray]) -> FloatArray:
        x = draw(n)
        bad = ~self._accept(x)
        for _ in range(self.max_tries - 1):
            if not bad.any():
                break
            idx = np.flatnonzero(bad)
            x[idx] = draw(len(idx))
            bad[idx] = ~self._accept(x[idx])
        if bad.any():
            # Bounded effort: clip the stragglers so that bounds always hold;
            # they may still fail ``validity`` (the OMPL wrapper reports that).
            _log.debug("%d of %d samples not accepted after %d tries; clipped", int(bad.sum()), n, self.max_tries)
            x[bad] = np.clip(x[bad], self.low, self.high)
            if self.angle_indices:
                ang = list(self.angle_indices)
                x[:, ang] = wrap_angles(x[:, ang])
        return x

    def sample(self, n: int) -> tuple[FloatArray, BoolArray]:
        """``n`` samples following the chosen reading of Algorithm 2.

        Returns
        -------
        samples, from_density
            ``(n, dim)`` states and ``(n,)`` flags marking the draws of the estimate.
        """
        n = int(n)
        use = np.zeros(n, dtype=bool)
        if self.mode == "literal":
            if self.converged:
                use[:] = True
            elif self._pending and n > 0:
                self._reestimate()
                use[0] = True  # only the call that re-estimated samples the density
        elif self.mode == "paper":
            use = self._paper_choice(n)
        elif self.estimate is not None:
            use = self.rng.random(n) < self.density_probability
        out = np.empty((n, self.dim))
        k = int(use.sum())
        if k:
            out[use] = self.from_density(k)
        if n - k:
            out[~use] = self.uniform(n - k)
        return out, use

    def _paper_choice(self, n: int) -> BoolArray:
        r"""Algorithm 2 as printed: which of ``n`` samples come from the estimate.

        A sample is a density draw when :math:`u \le` ``density_probability``
        and :math:`\mathcal{G} \ne \emptyset`, and then either the estimate
        is frozen (``optDensityFlag``) or :math:`|\mathcal{G}| \bmod n_v = 0`.
        In the latter case the density is re-estimated first, unless
        :math:`\mathcal{G}` has not changed since the last estimate: the
        estimate is a deterministic function of :math:`\mathcal{G}`, so
        re-estimating would give the same density and a divergence of 0
        (a spurious stop); the authors' code re-estimates once per new
        batch of goal trajectories too. Every other sample is uniform.
        """
        gate = self.rng.random(n) <= self.density_probability
        size = self.num_goal_trajectories
        if size == 0 or not gate.any():
            return np.zeros(n, dtype=bool)
        if self.converged:
            return gate
        if size % self.n_v != 0:
            return np.zeros(n, dtype=bool)
        if size != self._estimated_at:
            self._reestimate()
        return gate

    def sample_near(self, near: ArrayLike, distance: float, n: int) -> FloatArray:
        r"""``n`` draws uniform in the Euclidean ball of radius ``distance`` around ``near``.

        The ball is in state coordinates (angle differences wrapped); draws
        outside the bounds or rejected by ``validity`` are redrawn, and the
        last stragglers are replaced by ``near`` itself (clipped into the
        bounds), which is within any distance.
        """
        c = np.asarray(near, dtype=float).reshape(-1)
        d = max(_check_number("distance", distance), 0.0)

        def draw(k: int) -> FloatArray:
            g = self.rng.standard_normal((k, self.dim))
            g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-300)
            r = d * self.rng.random(k) ** (1.0 / self.dim)
            x = c + g * r[:, None]
            if self.angle_indices:
                ang = list(self.angle_indices)
                x[:, ang] = wrap_angles(x[:, ang])
            return x

        x = draw(n)
        bad = ~self._accept(x)
        for _ in range(self.max_tries - 1):
            if not bad.any():
                break
            idx = np.flatnonzero(bad)
            x[idx] = draw(len(idx))
            bad[idx] = ~self._accept(x[idx])
        if bad.any():
            x[bad] = np.clip(c, self.low, self.high)
        return x
