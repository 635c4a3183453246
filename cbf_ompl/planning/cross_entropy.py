r"""Adaptive sampling with the cross-entropy method (the paper's §VI, Algorithm 2).

Adaptive CBF-RRT* collects the trajectories that reach the goal in a set
:math:`\mathcal{G}` (each with its states :math:`\varphi_q` and cost
:math:`J(\varphi)`) and periodically replaces the sampling density by a
weighted Gaussian kernel density estimate (WGKDE) of the *elite*
trajectories. This module has two layers:

* a pure-numpy core, :class:`CrossEntropyDensity` (one WGKDE) and
  :class:`CrossEntropyEstimator` (the set :math:`\mathcal{G}`, the elite
  selection, re-estimation, the KL convergence test and the history);
* the OMPL edge, :class:`CrossEntropySampler`, an ``ob.ValidStateSampler``
  usable by our planner (through the numpy fast path
  :meth:`CrossEntropySampler.sample_array`) and by OMPL's own planners that
  draw valid states (PRM, PRM*) through :func:`install`.

The estimate
------------
Elite set. With costs :math:`J_1, \dots, J_{|\mathcal{G}|}`, the threshold
:math:`\gamma` is the :math:`\varrho`-quantile of the costs taken as an
*observed* cost (the inverted-CDF quantile: the smallest :math:`J_k` with
:math:`\#\{J \le J_k\} \ge \varrho |\mathcal{G}|`), and the elite set is
:math:`\mathfrak{E} = \{\varphi : J(\varphi) \le \gamma\}`. Because
:math:`\gamma` is itself a cost, :math:`\mathfrak{E}` always holds at least
the cheapest trajectory, which matters with few trajectories (with
:math:`\varrho = 0.1` and five trajectories only the best one is elite).

Discretisation. Each elite trajectory contributes ``e`` configurations evenly
spaced along the arc length of its *position* (first two components;
yaw and velocity have other units and would distort "evenly spaced"), linearly
interpolated between its dense states (angles along the shorter arc). Each
configuration carries its trajectory's cost.

Weights. For the :math:`m` elite configurations with costs
:math:`\mathcal{J}_i`,

.. math:: w_i = 1 - \frac{\mathcal{J}_i}{\sum_{j=1}^m \mathcal{J}_j},
          \qquad \tilde w_i = \frac{w_i}{\sum_k w_k},

the paper's weights, normalised so that the mixture integrates to one
(:math:`\sum_i w_i = m - 1`). Degenerate cases: a single configuration
(:math:`m = 1`, where :math:`w_1 = 0`) gets weight 1, and all-zero costs give
equal weights. Note that for large :math:`m` the weights are nearly equal;
that is the paper's formula, kept as is.

Kernel. The paper's isotropic kernel generalised to a per-dimension
bandwidth vector :math:`\sigma \in \mathbb{R}^n_{>0}`:

.. math:: \hat g(q) = \sum_{i=1}^m \tilde w_i \prod_{d=1}^n
          \frac{1}{\sqrt{2\pi}\,\sigma_d}
          \exp\!\Big(-\frac{\Delta_{id}^2}{2\sigma_d^2}\Big),
          \qquad \Delta_{id} = q_d - q_{i,d},

where for angular components :math:`\Delta_{id}` is wrapped into
:math:`[-\pi, \pi)` (the nearest image of a wrapped normal, accurate while
:math:`\sigma_d \ll \pi`). A scalar bandwidth is used for every component
(metres for position, radians for yaw, m/s for velocity). The paper writes
the one-dimensional constant :math:`1/(\sqrt{2\pi}\sigma)`; the product
constant here makes :math:`\hat g` a density on :math:`\mathbb{R}^n` and
cancels in the KL divergence anyway, since both estimates share
:math:`\sigma`.

Sampling from :math:`\hat g`: pick component :math:`i` with probability
:math:`\tilde w_i`, add :math:`\mathcal{N}(0, \operatorname{diag}\sigma^2)`,
wrap angles. Draws outside the state-space bounds (or rejected by the optional
validity callback) are *redrawn*, up to ``max_tries`` rounds, so the
samples follow :math:`\hat g` truncated to the bounds; the few that still fail
are clipped into the bounds (bounds are never violated). :meth:`density`
returns the untruncated :math:`\hat g`, which is what level-set plots need.

Convergence (the paper's ``optDensityFlag``). After each re-estimation the
divergence of the new estimate from the previous one is estimated by Monte
Carlo with :math:`M` draws :math:`x_k \sim \hat g_{new}` (untruncated, from
the estimator's own seeded generator):

.. math:: D_{KL}(\hat g_{new} \,\|\, \hat g_{old}) \approx \frac1M
          \sum_{k=1}^M \big[\log \hat g_{new}(x_k) - \log \hat g_{old}(x_k)\big],

each log-density evaluated with log-sum-exp so that far-away points do not
underflow to :math:`\log 0`. The estimator is unbiased; identical estimates
give exactly 0. When it falls below ``kl_threshold`` the estimate is frozen:
``converged`` becomes True, further trajectories are still counted but no
longer change the estimate or the history.

``freeze=False`` (documented deviation from the paper; the planner's
default) never sets ``converged``: the estimate keeps following the elite
set as :math:`\mathcal{G}` grows. The KL divergence is then a diagnostic,
computed and recorded at estimates 2, 3, 5, 9, 17, ... (None in between),
because each costs time proportional to :math:`|\mathcal{G}|`. Reason: with :math:`\varrho = 0.1` and :math:`n_v = 5` the first
estimates are built from the single best trajectory, and when that
trajectory is still the best at the next estimate the two estimates are
identical, so KL = 0 and the test freezes the density on one early, costly
trajectory (on the ``paper`` scene: at :math:`|\mathcal{G}| = 10`-15, a few
hundred iterations after the first solution, on 21-28 m paths, often in a
worse homotopy class than the optimum at about 17.5 m). The frozen density
then spends its share of samples refining that corridor for the rest of
the run.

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
    :class:`~cbf_ompl.planner.CBFRRTstar`): draw :math:`u \sim U(0, 1)`; if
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
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ompl import base as ob
from ompl import util as ou

from ..exceptions import ParameterError
from ..robots.base import Robot

__all__ = [
    "Adaptation",
    "CrossEntropyDensity",
    "CrossEntropyEstimator",
    "CrossEntropySampler",
    "KL_METHODS",
    "MODES",
    "discretize_trajectory",
    "elite_indices",
    "grid_kl",
    "install",
    "installed_samplers",
    "kde_weights",
    "space_bounds",
]

_log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
#: A batched validity test: states ``(N, n)`` -> ``(N,)`` booleans.
Validity = Callable[[FloatArray], ArrayLike]

#: Accepted values of the ``mode`` parameter.
MODES: tuple[str, ...] = ("literal", "paper", "persistent")
#: Accepted values of the ``kl_method`` parameter.
KL_METHODS: tuple[str, ...] = ("grid", "monte-carlo")

_TWO_PI = 2.0 * math.pi
# Rows of query points evaluated at once by log_density; bounds the
# (rows, m, n) temporary to a few tens of MB for large elite sets.
_CHUNK = 256


def _wrap(a: FloatArray) -> FloatArray:
    r"""Wrap angles into :math:`[-\pi, \pi)`."""
    return np.mod(a + math.pi, _TWO_PI) - math.pi


# ---------------------------------------------------------------- parameters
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


# ---------------------------------------------------------------- building blocks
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


def kde_weights(costs: ArrayLike) -> FloatArray:
    r"""Normalised WGKDE weights :math:`\tilde w_i` of the elite configurations.

    :math:`w_i = 1 - \mathcal{J}_i / \sum_j \mathcal{J}_j`, then
    :math:`\tilde w_i = w_i / \sum_k w_k`. A single configuration gets weight
    1; if the raw weights sum to zero (all costs zero) they are equal.
    """
    c = np.asarray(costs, dtype=float).reshape(-1)
    if c.size == 0:
        raise ParameterError("costs", [], "need at least one elite configuration")
    if c.size == 1:
        return np.ones(1)
    total = c.sum()
    if total <= 0.0:
        return np.full(c.size, 1.0 / c.size)
    w = 1.0 - c / total
    return w / w.sum()


def discretize_trajectory(
    states: ArrayLike, e: int, angle_indices: Sequence[int] = ()
) -> FloatArray:
    """``e`` configurations evenly spaced along a trajectory's position arc length.

    Parameters
    ----------
    states
        ``(L, n)`` dense states, ``L >= 1``, ``n >= 2`` (position first).
    e
        Number of configurations, ``>= 1``; ``e = 1`` returns the midpoint.
    angle_indices
        Angular components, interpolated along the shorter arc and wrapped.

    Returns
    -------
    ndarray
        ``(e, n)``. A trajectory of zero length (one state, or not moving)
        is spaced by state index instead.
    """
    q = np.asarray(states, dtype=float)
    if q.ndim != 2 or q.shape[0] < 1:
        raise ParameterError("states", q.shape, "must be an (L, n) array with L >= 1")
    if q.shape[0] == 1:
        return np.repeat(q, e, axis=0)
    seg = np.linalg.norm(np.diff(q[:, :2], axis=0), axis=1)
    s = np.concatenate(([0.0], np.cumsum(seg)))
    if s[-1] <= 0.0:
        s = np.arange(len(q), dtype=float)
    targets = np.linspace(0.0, s[-1], e) if e > 1 else np.array([0.5 * s[-1]])
    k = np.clip(np.searchsorted(s, targets, side="right") - 1, 0, len(q) - 2)
    span = s[k + 1] - s[k]
    t = np.divide(targets - s[k], span, out=np.zeros_like(targets), where=span > 0.0)
    delta = q[k + 1] - q[k]
    ang = list(angle_indices)
    if ang:
        delta[:, ang] = _wrap(delta[:, ang])
    out = q[k] + t[:, None] * delta
    if ang:
        out[:, ang] = _wrap(out[:, ang])
    return out


# ---------------------------------------------------------------- the density
class CrossEntropyDensity:
    r"""One weighted Gaussian KDE :math:`\hat g` (see the module docstring).

    Parameters
    ----------
    points
        ``(m, n)`` kernel centres (elite configurations).
    weights
        ``(m,)`` normalised weights :math:`\tilde w` (non-negative, sum 1).
    bandwidth
        ``(n,)`` per-dimension :math:`\sigma`, all positive.
    angle_indices
        Components whose differences are wrapped into :math:`[-\pi, \pi)`.
    """

    def __init__(
        self,
        points: ArrayLike,
        weights: ArrayLike,
        bandwidth: ArrayLike,
        angle_indices: Sequence[int] = (),
    ) -> None:
        self.points: FloatArray = np.atleast_2d(np.asarray(points, dtype=float))
        self.weights: FloatArray = np.asarray(weights, dtype=float).reshape(-1)
        self.bandwidth: FloatArray = np.asarray(bandwidth, dtype=float).reshape(-1)
        self.angle_indices: tuple[int, ...] = tuple(int(i) for i in angle_indices)
        m, n = self.points.shape
        if self.weights.shape != (m,):
            raise ParameterError("weights", self.weights.shape, f"must have shape ({m},)")
        if self.bandwidth.shape != (n,) or np.any(self.bandwidth <= 0.0):
            raise ParameterError("bandwidth", self.bandwidth.tolist(), f"must be {n} positive values")
        if np.any(self.weights < 0.0) or not math.isclose(float(self.weights.sum()), 1.0, rel_tol=1e-9):
            raise ParameterError("weights", self.weights.tolist(), "must be non-negative and sum to 1")
        self._log_w = np.log(np.maximum(self.weights, np.finfo(float).tiny))
        self._log_norm = float(np.sum(np.log(math.sqrt(_TWO_PI) * self.bandwidth)))

    @property
    def dim(self) -> int:
        """State dimension :math:`n`."""
        return int(self.points.shape[1])

    def log_density(self, x: ArrayLike) -> FloatArray:
        r""":math:`\log \hat g(x)` for ``(N, n)`` points, by log-sum-exp over the kernels."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        out = np.empty(len(x))
        ang = list(self.angle_indices)
        for lo in range(0, len(x), _CHUNK):
            d = x[lo : lo + _CHUNK, None, :] - self.points[None, :, :]
            if ang:
                d[..., ang] = _wrap(d[..., ang])
            a = self._log_w[None, :] - 0.5 * np.sum((d / self.bandwidth) ** 2, axis=2)
            amax = a.max(axis=1)
            out[lo : lo + _CHUNK] = amax + np.log(np.exp(a - amax[:, None]).sum(axis=1))
        return out - self._log_norm

    def density(self, x: ArrayLike) -> FloatArray:
        r""":math:`\hat g(x)` for ``(N, n)`` points (untruncated; for level-set plots)."""
        return np.exp(self.log_density(x))

    def draw(self, rng: np.random.Generator, n: int) -> FloatArray:
        """``n`` draws of the untruncated mixture (angles wrapped), shape ``(n, dim)``."""
        comp = rng.choice(len(self.weights), size=n, p=self.weights)
        x = self.points[comp] + rng.standard_normal((n, self.dim)) * self.bandwidth
        if self.angle_indices:
            ang = list(self.angle_indices)
            x[:, ang] = _wrap(x[:, ang])
        return x

    def kl_from(self, old: CrossEntropyDensity, rng: np.random.Generator, samples: int) -> float:
        r"""Monte-Carlo :math:`D_{KL}(\text{self} \,\|\, \text{old})` with ``samples`` draws from ``self``."""
        x = self.draw(rng, samples)
        return float(np.mean(self.log_density(x) - old.log_density(x)))

    def marginal(self, dims: Sequence[int]) -> CrossEntropyDensity:
        """The marginal density of components ``dims`` (a product kernel marginalises per kernel)."""
        d = list(dims)
        ang = [d.index(a) for a in self.angle_indices if a in d]
        return CrossEntropyDensity(self.points[:, d], self.weights, self.bandwidth[d], ang)


def grid_kl(old: CrossEntropyDensity, new: CrossEntropyDensity, low: ArrayLike, high: ArrayLike, n: int) -> float:
    r"""The authors' grid divergence of two estimates' position marginals.

    .. math:: D = \sum_k \hat g_{old}(x_k) \log_2 \frac{\hat g_{old}(x_k)}{\hat g_{new}(x_k)}

    over the ``n x n`` grid :math:`x_k` spanning ``low``..``high`` (the first
    two components), with unnormalised density values, as
    ``KLdiv`` in ``optimizingCBF_RRTstr.py`` of AhmadgAhmad/Adaptive_CBFRRTstar
    computes it (there on ``linspace(-2, 18, 40)``); the threshold 0.1 of
    their code refers to this quantity. It is :math:`D_{KL}(\hat g_{old}\|\hat g_{new})`
    in bits times the inverse cell area, up to the mass outside the grid.
    """
    lo = np.asarray(low, dtype=float).reshape(-1)
    hi = np.asarray(high, dtype=float).reshape(-1)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    lo_old = old.marginal((0, 1)).log_density(grid)
    lo_new = new.marginal((0, 1)).log_density(grid)
    return float(np.sum(np.exp(lo_old) * (lo_old - lo_new)) / math.log(2.0))


# ---------------------------------------------------------------- the estimator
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
        self._trajectories.append(discretize_trajectory(q, self.points_per_trajectory, self.angle_indices))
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
            # Without the freeze the KL is only a diagnostic, and one costs
            # O(|G|) (every elite point of two estimates at kl_samples draws),
            # so it is evaluated at estimates 2, 3, 5, 9, 17, ... only: O(|G|)
            # per run instead of O(|G|^2). The draws are made either way, so
            # the random stream (and the run) does not depend on that choice.
            j = len(self.history)  # estimates made so far (>= 1 here)
            if self.kl_method == "grid":
                kl = grid_kl(self.estimate, new, self.low, self.high, self.kl_grid)
            elif self.freeze or j & (j - 1) == 0:
                kl = new.kl_from(self.estimate, self.rng, self.kl_samples)
            else:
                new.draw(self.rng, self.kl_samples)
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
                x[:, ang] = _wrap(x[:, ang])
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
                x[:, ang] = _wrap(x[:, ang])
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


# ---------------------------------------------------------------- OMPL edge
def space_bounds(space: Any, robot: Robot) -> tuple[FloatArray, FloatArray]:
    """Per-component bounds ``(low, high)`` of a robot's OMPL state space.

    The non-angular components take the space's ``RealVectorBounds`` in
    order (SE2: x, y; RealVector: all); angular ones are ``[-pi, pi)``.
    """
    b = space.getBounds()
    lo, hi = list(b.low), list(b.high)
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
        ``"persistent"`` (default) or ``"literal"``; see the module docstring.
    validity
        Optional batched test ``(N, n) -> (N,)`` bool (e.g. free positions,
        ``lambda q: scene.is_free(q[:, :2])``); rejected draws are redrawn.
    max_tries
        Redraw rounds for out-of-bounds or invalid draws, default 20.
    freeze
        Whether the KL test may freeze the estimate (the paper's
        ``optDensityFlag``), default True; False keeps re-estimating every
        ``n_v`` goal trajectories for the whole run (see the module docstring).
    kl_method
        ``"monte-carlo"`` (default): :math:`D_{KL}(\hat g_{new}\|\hat g_{old})`
        from ``kl_samples`` draws; ``"grid"``: :func:`grid_kl` on a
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
        low, high = space_bounds(si.getStateSpace(), robot)
        self.estimator = CrossEntropyEstimator(
            low, high, robot.angle_indices, self.rng,
            rho=rho, points_per_trajectory=points_per_trajectory, bandwidth=bandwidth, n_v=n_v,
            kl_threshold=kl_threshold, kl_samples=kl_samples, density_probability=density_probability,
            mode=mode, validity=validity, max_tries=max_tries, freeze=freeze,
            kl_method=kl_method, kl_grid=kl_grid,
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
        """One :class:`Adaptation` per estimate, oldest first."""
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
        self.robot.state_to_ompl(q, state)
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
        c = self.robot.state_from_ompl(near)
        est = self.estimator
        for _ in range(max(1, self.getNrAttempts())):
            q = est.sample_near(c, distance, 1)[0]
            self.robot.state_to_ompl(q, state)
            dist = self.si_.distance(near, state)
            if dist > distance > 0.0:
                delta = q - c
                if est.angle_indices:
                    ang = list(est.angle_indices)
                    delta[ang] = _wrap(delta[ang])
                q = c + delta * (distance / dist) * (1.0 - 1e-12)
                if est.angle_indices:
                    q[ang] = _wrap(q[ang])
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
