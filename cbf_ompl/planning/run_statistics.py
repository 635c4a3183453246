"""What a CBF-RRT* run reports: statistics, the adaptive sampler's record and OMPL progress rows.

:class:`RunStatisticsBase` sits between :class:`~cbf_ompl.planning.tree_planner.TreePlannerBase`
and :class:`~cbf_ompl.planning.planner.CBFRRTstar` in one inheritance chain
(a Python class cannot derive from an OMPL class and another Python class,
see DEVELOPERS.md). It reads the counters the planner keeps (``iterations``,
``rewires``, ``qp_solves``, ``shortcuts``, ``informed_samples``, the first-solution fields,
``goal_trajectories``, ``progress``, ``preset``, ``_vss``) and the tree.
"""

from __future__ import annotations

import math

from typing import Any

from .adaptive_sampling import cem_statistics
from .tree_planner import TreePlannerBase

__all__ = [
    "RunStatisticsBase",
]


class RunStatisticsBase(TreePlannerBase):
    """Statistics and progress of a CBF-RRT* planner (see the module docstring)."""

    @property
    def vertices(self) -> int:
        """Number of tree vertices (goal leaves included)."""
        return len(self._tree)

    @property
    def best_cost(self) -> float:
        """The tree's cost (reference-point arc length) of the best accepted goal vertex (``inf`` without one).

        What the iterations minimise. :meth:`statistics` reports the
        objective's cost of the returned path instead (:attr:`reported_cost`);
        the two agree to rounding where OMPL's distance is the position
        distance and the objective is path length (our setups).
        """
        g = self.best_goal_vertex()
        return self._tree.cost(g) if g >= 0 else math.inf

    @property
    def sampler(self) -> Any:
        """The adaptive variant's valid state sampler (None before setup or when not adaptive)."""
        return self._vss

    @property
    def num_goal_trajectories(self) -> int:
        """:math:`|\\mathcal{G}|`."""
        return len(self.goal_trajectories)

    @property
    def sampler_adaptations(self) -> int | None:
        """Adaptations (CEM iterations) reported by the adaptive sampler (None without one)."""
        return cem_statistics(self._vss)["sampler_adaptations"]

    @property
    def sampler_kl(self) -> float | None:
        """Last KL divergence reported by the adaptive sampler (None without one)."""
        return cem_statistics(self._vss)["sampler_kl"]

    @property
    def sampler_kl_history(self) -> list[float | None] | None:
        """The divergence at each CEM iteration, oldest first; None without a sampler.

        See :func:`~cbf_ompl.planning.adaptive_sampling.cem_statistics`.
        """
        return cem_statistics(self._vss)["sampler_kl_history"]

    def statistics(self) -> dict[str, Any]:
        """Run statistics: iterations, vertices, costs, first-solution data, QP solves, ...

        ``best_cost`` is the problem's objective's cost of the exact path
        reported to the problem definition (``inf`` without one), the cost
        OMPL's Benchmark and og.RRTstar report; ``tree_cost`` is the tree's
        own measure of it (the reference point's arc length; with
        ``cost="arrival_time"`` the arrival time [s], which equals the last
        entry of the tree's times along that path, bit for bit).

        For the adaptive variant also the CEM record: ``sampler_adaptations``
        (CEM iterations), ``sampler_kl`` (the last divergence),
        ``sampler_kl_history`` (one per iteration), ``sampler_converged``
        and ``density_converged_vertices`` / ``_iteration`` (when the KL
        stop froze the density).

        The rewire rule in time (moving scenes; ``native/src/plan/retime.hpp``):
        ``retime_checks`` (re-timed subtrees checked), ``retime_edges``
        (edges re-verified), ``retime_refusals`` (rewires and shortcuts
        refused because an edge failed the gate at its new times) and
        ``retime_cap_refusals`` (refused: the subtree exceeded
        ``retime_max_subtree``); all 0 in static scenes.
        """
        return {
            "iterations": self.iterations,
            "vertices": self.vertices,
            "best_cost": self.reported_cost,
            "tree_cost": self.best_cost,
            "first_solution_time": self.first_solution_time,
            "first_solution_vertices": self.first_solution_vertices,
            "first_solution_iteration": self.first_solution_iteration,
            "qp_solves": self.qp_solves,
            "rewires": self.rewires,
            "short_extensions": self.short_extensions,
            "held_steerings": self.held_steerings,
            "shortcuts": self.shortcuts,
            "informed_samples": self.informed_samples,
            **self._tree.retime_counts,
            "goal_trajectories": len(self.goal_trajectories),
            **cem_statistics(self._vss),
            "density_converged_vertices": self.density_converged_vertices,
            "density_converged_iteration": self.density_converged_iteration,
            "preset": self.preset,
        }

    @staticmethod
    def progress_properties() -> list[str]:
        """OMPL-style progress property names (sorted; Benchmark adds ``"time REAL"``)."""
        return ["best cost REAL", "iterations INTEGER", "vertices INTEGER"]

    def progress_ompl(self) -> list[dict[str, str]]:
        """:attr:`progress` as OMPL Benchmark ``runsProgressData`` rows (strings, with ``time REAL``)."""
        return [
            {
                "time REAL": f"{p['time']:.6f}",
                "best cost REAL": repr(p["best_cost"]) if math.isfinite(p["best_cost"]) else "inf",
                "iterations INTEGER": str(int(p["iterations"])),
                "vertices INTEGER": str(int(p["vertices"])),
            }
            for p in self.progress
        ]

    def _record_progress(self, t: float) -> None:
        self.progress.append(
            {
                "time": t,
                "vertices": float(len(self._tree)),
                "best_cost": self.best_cost,
                "iterations": float(self.iterations),
            }
        )
