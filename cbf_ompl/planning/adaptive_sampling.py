r"""The adaptive variant's sampler, built from the planner's ``sampler_*`` parameters, and its CEM record.

:class:`~cbf_ompl.planning.planner.CBFRRTstar` with ``adaptive=True`` draws from a
cross-entropy sampler (the paper's §VI, Algorithm 2,
:class:`~cbf_ompl.planning.cross_entropy.CrossEntropySampler`). This module builds it
(:func:`make_adaptive_sampler`) and reads its record
(:func:`cem_statistics`): CEM iterations, the KL divergence at each
iteration and whether the KL stop froze the density. Any
:class:`AdaptiveSampler` works (one that is also an :class:`ArraySampler`
runs in the native loop); record attributes it lacks read as None.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

from numpy.typing import ArrayLike, NDArray

from ..robots import Robot
from .cross_entropy import CrossEntropySampler

__all__ = [
    "AdaptiveSampler",
    "ArraySampler",
    "cem_statistics",
    "make_adaptive_sampler",
    "sampler_attr",
]


@runtime_checkable
class AdaptiveSampler(Protocol):
    """A valid-state sampler that the adaptive planner feeds with each new goal trajectory.

    Install one with ``si.setValidStateSamplerAllocator``;
    :class:`~cbf_ompl.planning.cross_entropy.CrossEntropySampler` is one.
    """

    def add_goal_trajectory(self, states: ArrayLike, cost: float) -> None:
        """Learn from a trajectory (``(L, state_dim)``) that reached the goal, with its cost."""
        ...


@runtime_checkable
class ArraySampler(Protocol):
    """A sampler that also draws states as arrays: the loops then skip OMPL states (and the native loop can run)."""

    def sample_array(self, n: int) -> NDArray[Any]:
        """``n`` samples as a ``(n, state_dim)`` array."""
        ...


def make_adaptive_sampler(si: Any, robot: Robot, values: Mapping[str, Any]) -> Any:
    """The user's adaptive sampler if the space information has one, else a new CrossEntropySampler.

    A sampler installed with ``si.setValidStateSamplerAllocator`` that has
    ``add_goal_trajectory`` is used as is; otherwise a
    :class:`~cbf_ompl.planning.cross_entropy.CrossEntropySampler` is built from the
    ``sampler_*`` entries of ``values`` (the planner's parameters). Modes
    ``"literal"`` and ``"paper"`` always freeze the density at the KL stop,
    as Algorithm 2 reads.
    """
    try:
        vss = si.allocValidStateSampler()
    except Exception:  # noqa: BLE001 - fall back to our own sampler
        vss = None
    if isinstance(vss, AdaptiveSampler):
        return vss
    v = values
    return CrossEntropySampler(
        si,
        robot,
        rho=v["sampler_rho"],
        points_per_trajectory=v["sampler_points"],
        bandwidth=v["sampler_bandwidth"],
        n_v=v["sampler_n_v"],
        kl_threshold=v["sampler_kl_threshold"],
        density_probability=v["sampler_density_probability"],
        mode=v["sampler_mode"],
        freeze=bool(v["sampler_freeze"]) or v["sampler_mode"] in ("literal", "paper"),
        kl_method=v["sampler_kl_method"],
        check_ompl_validity=False,
    )


def sampler_attr(vss: Any, names: tuple[str, ...]) -> Any:
    """The first of ``names`` that sampler ``vss`` has (None without a sampler or without any of them).

    A probe, not an interface check: these record attributes are optional
    for a user's sampler, and other samplers spell them differently.
    """
    if vss is None:
        return None
    for nm in names:
        if hasattr(vss, nm):
            return getattr(vss, nm)
    return None


def cem_statistics(vss: Any) -> dict[str, Any]:
    """The CEM record of sampler ``vss`` (every value None without one).

    Keys: ``sampler_adaptations`` (CEM iterations), ``sampler_kl`` (the last
    divergence), ``sampler_converged`` (the KL stop fired) and
    ``sampler_kl_history`` (the divergence at each CEM iteration, oldest
    first; the first estimate has none, nor have the estimates whose
    diagnostic divergence was skipped without the freeze).
    """
    history = sampler_attr(vss, ("history",))
    return {
        "sampler_adaptations": sampler_attr(vss, ("adaptations", "num_adaptations", "n_adaptations")),
        "sampler_kl": sampler_attr(vss, ("last_kl", "kl", "kl_divergence")),
        "sampler_converged": sampler_attr(vss, ("converged",)),
        "sampler_kl_history": None if history is None else [a.kl for a in history],
    }
