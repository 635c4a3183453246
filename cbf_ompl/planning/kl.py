r"""The divergence between successive cross-entropy estimates, and the KL stop.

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

Two divergences are offered (``kl_method``): ``"monte-carlo"``, the estimate
above (:meth:`~cbf_ompl.planning.density.CrossEntropyDensity.kl_from`), and
``"grid"``, :func:`grid_kl`, the measure of the authors' code.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .density import CrossEntropyDensity

__all__ = [
    "KL_METHODS",
    "divergence",
    "grid_kl",
]

#: Accepted values of the ``kl_method`` parameter.
KL_METHODS: tuple[str, ...] = ("grid", "monte-carlo")


def grid_kl(
    old: CrossEntropyDensity, new: CrossEntropyDensity, low: ArrayLike, high: ArrayLike, n: int, position_dim: int = 2
) -> float:
    r"""The authors' grid divergence of two estimates' position marginals.

    .. math:: D = \sum_k \hat g_{old}(x_k) \log_2 \frac{\hat g_{old}(x_k)}{\hat g_{new}(x_k)}

    over the ``n^D`` grid :math:`x_k` spanning ``low``..``high`` on the first
    ``position_dim`` (:math:`D`) components, the reference point (``n x n``
    in 2-D), with unnormalised density values, as
    ``KLdiv`` in ``optimizingCBF_RRTstr.py`` of AhmadgAhmad/Adaptive_CBFRRTstar
    computes it (there on ``linspace(-2, 18, 40)``); the threshold 0.1 of
    their code refers to this quantity. It is :math:`D_{KL}(\hat g_{old}\|\hat g_{new})`
    in bits times the inverse cell area, up to the mass outside the grid.
    """
    lo = np.asarray(low, dtype=float).reshape(-1)
    hi = np.asarray(high, dtype=float).reshape(-1)
    dims = tuple(range(int(position_dim)))
    # indexing="xy" keeps the 2-D grid's point order (the sum's rounding) as it was.
    axes = np.meshgrid(*(np.linspace(lo[i], hi[i], n) for i in dims))
    grid = np.column_stack([a.ravel() for a in axes])
    lo_old = old.marginal(dims).log_density(grid)
    lo_new = new.marginal(dims).log_density(grid)
    return float(np.sum(np.exp(lo_old) * (lo_old - lo_new)) / math.log(2.0))


def divergence(
    old: CrossEntropyDensity,
    new: CrossEntropyDensity,
    estimates_made: int,
    rng: np.random.Generator,
    *,
    method: str,
    samples: int,
    grid: int,
    low: ArrayLike,
    high: ArrayLike,
    freeze: bool,
    position_dim: int = 2,
) -> float | None:
    r"""The divergence of ``new`` from ``old`` recorded at a re-estimate, or None where it is skipped.

    Parameters
    ----------
    old, new
        The previous and the new estimate.
    estimates_made
        Estimates made before ``new`` (at least 1).
    rng
        The estimator's generator (the Monte-Carlo draws).
    method
        One of :data:`KL_METHODS`.
    samples
        :math:`M`, the Monte-Carlo draws.
    grid
        Grid points per axis of :func:`grid_kl`.
    low, high
        State bounds; :func:`grid_kl` spans their first ``position_dim`` components.
    freeze
        Whether the divergence can stop the estimate (otherwise it is a diagnostic).
    position_dim
        Components of the reference point (the grid's dimension).
    """
    # Without the freeze the KL is only a diagnostic, and one costs
    # O(|G|) (every elite point of two estimates at kl_samples draws),
    # so it is evaluated at estimates 2, 3, 5, 9, 17, ... only: O(|G|)
    # per run instead of O(|G|^2). The draws are made either way, so
    # the random stream (and the run) does not depend on that choice.
    j = estimates_made
    if method == "grid":
        return grid_kl(old, new, low, high, grid, position_dim)
    if freeze or j & (j - 1) == 0:
        return new.kl_from(old, rng, samples)
    new.draw(rng, samples)
    return None
