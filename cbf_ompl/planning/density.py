r"""The weighted Gaussian kernel density estimate (WGKDE) of elite configurations.

The cross-entropy sampler (:mod:`cbf_ompl.planning.cross_entropy`) replaces
its sampling density by a WGKDE :math:`\hat g` of the elite goal
trajectories; this module holds one such estimate and its building blocks.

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

Sampling from :math:`\hat g` (:meth:`CrossEntropyDensity.draw`): pick
component :math:`i` with probability :math:`\tilde w_i`, add
:math:`\mathcal{N}(0, \operatorname{diag}\sigma^2)`, wrap angles.
:meth:`CrossEntropyDensity.density` is the untruncated :math:`\hat g`, which
is what level-set plots need.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import ParameterError

__all__ = [
    "CrossEntropyDensity",
    "discretize_trajectory",
    "kde_weights",
    "wrap_angles",
]

FloatArray = NDArray[np.float64]

_TWO_PI = 2.0 * math.pi
# Rows of query points evaluated at once by log_density; bounds the
# (rows, m, n) temporary to a few tens of MB for large elite sets.
_CHUNK = 256


def wrap_angles(a: FloatArray) -> FloatArray:
    r"""Wrap angles into :math:`[-\pi, \pi)`."""
    return np.mod(a + math.pi, _TWO_PI) - math.pi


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
    states: ArrayLike, e: int, angle_indices: Sequence[int] = (), position_dim: int = 2
) -> FloatArray:
    """``e`` configurations evenly spaced along a trajectory's position arc length.

    Parameters
    ----------
    states
        ``(L, n)`` dense states, ``L >= 1``, ``n >= position_dim`` (the
        reference point first, as the search tree stores it).
    e
        Number of configurations, ``>= 1``; ``e = 1`` returns the midpoint.
    angle_indices
        Angular components, interpolated along the shorter arc and wrapped.
    position_dim
        Number of leading position components the arc length is measured
        over (the robot's ``workspace_dim``: 2 or 3).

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
    seg = np.linalg.norm(np.diff(q[:, : int(position_dim)], axis=0), axis=1)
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
        delta[:, ang] = wrap_angles(delta[:, ang])
    out = q[k] + t[:, None] * delta
    if ang:
        out[:, ang] = wrap_angles(out[:, ang])
    return out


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
                d[..., ang] = wrap_angles(d[..., ang])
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
            x[:, ang] = wrap_angles(x[:, ang])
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
