r"""Path shortcutting on a CBF-RRT* tree (RRT*-Smart style path optimisation).

Not part of the paper's Algorithm 1: a step of
:class:`~cbf_ompl.planning.planner.CBFRRTstar` (parameter ``path_shortcut``, on by
default, off in the ``paper`` preset, see
:data:`cbf_ompl.planning.presets.PAPER_DEVIATIONS`). The native core runs its
port, ``cbf_ompl/native/src/plan/shortcut.hpp``, inside its slices; this class
is the specification and test oracle of that port, and runs the step on the
Python reference loop (and for :mod:`cbf_ompl.ompl_edge.simplify`). It follows the path
optimisation of RRT*-Smart (Nasir et al., 2013), with exact CLF-CBF-QP
steering in place of a straight-line collision check:

Walk the best path from its goal vertex :math:`v_k` back to the root. For the
current vertex :math:`v_j`, steer exactly from each earlier path vertex
:math:`v_i` (:math:`i < j - 1`) to :math:`v_j`, most promising first (by the
lower bound :math:`c(v_i) + \|p_i - p_j\|`), all competing for one bound, and
reparent :math:`v_j` to the cheapest :math:`v_i` that reaches it for less
than :math:`c(v_j)`. Continue from :math:`v_i` if one was found, else from
:math:`v_{j-1}`.

Why it is sound on a tree: exact steering ends *exactly* at the target
state (terminal connection), so a reparented vertex keeps its state and its
children's edges stay attached, as in rewiring. Reparenting :math:`v_j`
changes only the costs of :math:`v_j`'s descendants; the walk then moves to
an ancestor of :math:`v_j`, whose cost is unchanged, so all shortcuts of one
walk can be decided on one snapshot of the costs and applied afterwards.
Every edge comes from the same gated steering as every other edge, so the
safety contract holds unchanged.

Exact steering from :math:`v_i` to :math:`v_j` depends on the two states
only, so a pair that failed for an intrinsic reason (stalled, infeasible,
unsafe, budget, connection) is remembered and not tried again; pruned and
interrupted attempts are not remembered (they depend on the bound or the
clock): ``remember="failed"``, for callers whose indices or costs change
between walks in other ways.

On a tree (``remember="tried"``, the planner's walk and the core's,
``native/src/plan/shortcut.hpp``) every attempt that ran to its end is
remembered, pruned and reached ones too, and only interrupted ones are
tried again. While :math:`v_i` is an ancestor of :math:`v_j` the tree path
between them only gets cheaper (a rewire or shortcut between them lowers
:math:`c(v_j) - c(v_i)`; one above :math:`v_i` shifts both costs alike), so a
later attempt's arc budget :math:`c(v_j) - \epsilon - c(v_i)` is at most the
first one's, and the steered trajectory does not depend on the budget (a
smaller one only prunes it sooner): an attempt that gave no shortcut once
gives none again (up to the rounding of shifted costs, far below
:math:`\epsilon`). A walk over an unchanged path then steers nothing, and one
over a path whose first part changed steers only the pairs with a new
vertex (issue 24 target 4: the walk was quadratic in the path's length on
every improvement).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..exceptions import ParameterError
from ..steering import ExactSteering, SteerStatus

__all__ = [
    "PathShortcutter",
    "Shortcut",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
Edge = tuple[FloatArray, FloatArray, FloatArray]

# Failures that depend on the two states only (not on a bound or a clock).
_INTRINSIC_FAILURES = frozenset(
    int(s)
    for s in (
        SteerStatus.INFEASIBLE,
        SteerStatus.UNSAFE_STEP,
        SteerStatus.BUDGET_EXHAUSTED,
        SteerStatus.STALLED,
        SteerStatus.CONNECTION_FAILED,
    )
)

_INTERRUPTED = int(SteerStatus.INTERRUPTED)


@dataclass(frozen=True)
class Shortcut:
    """One proposed reparenting of a path vertex.

    Attributes
    ----------
    vertex
        The path vertex :math:`v_j` that gets a new parent.
    parent
        Its new parent :math:`v_i`, an earlier vertex of the same path.
    cost
        :math:`v_j`'s new cost-to-come [m].
    edge
        ``(states, inputs, durations)`` of the exact trajectory
        :math:`v_i \to v_j`; its last state equals :math:`v_j`'s state.
    arc
        The edge's arc length [m].
    """

    vertex: int
    parent: int
    cost: float
    edge: Edge
    arc: float


class PathShortcutter:
    """Propose shortcuts along a root-to-goal vertex chain with exact steering.

    Parameters
    ----------
    steering
        The exact steering used for the shortcut edges (typically with a
        larger step budget than the planner's near-set steering, since a
        shortcut can span the whole path).
    cost_eps
        A shortcut must lower a vertex's cost by more than this [m].
    remember
        ``"failed"``: pairs that failed for an intrinsic reason are not
        tried again; ``"tried"``: no pair is tried again unless its attempt
        was interrupted (for a tree's stable vertex ids, see the module
        docstring).
    max_span
        Candidates farther than this from :math:`v_j` (straight distance of
        the workspace components) are not steered [m]. The core uses what
        its step budget can cover (``plan/shortcut.hpp``, ``shortcut_span``:
        a farther pair cannot be reached, so nothing is lost); ``inf`` here
        steers them and they fail.
    """

    def __init__(
        self, steering: ExactSteering, cost_eps: float = 1e-12, remember: str = "failed", max_span: float = math.inf
    ) -> None:
        if remember not in ("failed", "tried"):
            raise ParameterError("remember", remember, 'must be "failed" or "tried"')
        if not max_span > 0.0:
            raise ParameterError("max_span", max_span, "must be positive")
        self.steering = steering
        self.cost_eps = float(cost_eps)
        self.remember = remember
        self.max_span = float(max_span)
        self._failed: set[tuple[int, int]] = set()
        #: Exact-steering attempts made (over the shortcutter's life).
        self.attempts = 0
        #: Shortcuts proposed (over the shortcutter's life).
        self.found = 0
        #: QP solves of those attempts (over the shortcutter's life).
        self.qp_solves = 0

    def clear(self) -> None:
        """Forget failed pairs and counters (the tree they refer to is gone)."""
        self._failed.clear()
        self.attempts = 0
        self.found = 0
        self.qp_solves = 0

    def shortcuts(
        self,
        chain: NDArray[np.int64],
        states: FloatArray,
        costs: FloatArray,
        stop: Callable[[], bool] | None = None,
    ) -> list[Shortcut]:
        """Shortcuts for the path ``chain`` (root first), decided on these costs.

        Parameters
        ----------
        chain
            Vertex indices from the root to the goal vertex.
        states, costs
            The tree's vertex states ``(V, n)`` and costs-to-come ``(V,)``
            (read only).
        stop
            Stops the walk (and a running steering) when it returns True.

        Returns
        -------
        list of Shortcut
            In walk order (goal end first); each vertex appears at most once.
            Apply them in this order with a reparenting that shifts every
            descendant's cost by the vertex's change: each later shortcut's
            vertex is an ancestor of the earlier ones, so its change then
            reaches them too (the reverse order would overwrite it).
        """
        chain = np.asarray(chain, dtype=np.int64)
        out: list[Shortcut] = []
        pos = len(chain) - 1
        while pos >= 2 and not (stop is not None and stop()):
            j = int(chain[pos])
            cands = chain[: pos - 1]
            cands = cands[np.array([(int(i), j) not in self._failed for i in cands], dtype=bool)]
            # Straight distance between the reference points (the leading workspace components).
            d = int(self.steering.robot.workspace_dim)
            gap = states[cands, :d] - states[j, :d]
            dist = np.sqrt(np.einsum("ij,ij->i", gap, gap))
            lower = costs[cands] + dist
            bound = costs[j] - self.cost_eps
            keep = (lower < bound) & (dist <= self.max_span)
            cands = cands[keep][np.argsort(lower[keep], kind="stable")]
            best_pos = -1
            if len(cands):
                res = self.steering.steer(
                    states[cands],
                    np.repeat(states[j][None, :], len(cands), axis=0),
                    stop,
                    cost_offsets=costs[cands],
                    cost_bounds=np.full(len(cands), bound),
                    shared_bound=True,
                )
                self.attempts += len(cands)
                self.qp_solves += int(np.sum(res.qp_solves))
                for k, code in enumerate(res.status.tolist()):
                    if code in _INTRINSIC_FAILURES or (self.remember == "tried" and code != _INTERRUPTED):
                        self._failed.add((int(cands[k]), j))
                # A run with no step has no edge to give (only for a duplicate state).
                total = np.where(res.reached & (res.num_states >= 2), costs[cands] + res.arc_length, np.inf)
                k = int(np.argmin(total))
                if total[k] < bound:
                    i = int(cands[k])
                    n = int(res.num_states[k])
                    edge = (res.states[k, :n].copy(), res.inputs[k, : n - 1].copy(), res.durations[k, : n - 1].copy())
                    out.append(Shortcut(j, i, float(total[k]), edge, float(res.arc_length[k])))
                    best_pos = int(np.flatnonzero(chain == i)[0])
            pos = best_pos if best_pos >= 0 else pos - 1
        self.found += len(out)
        if out:
            log.debug("shortcut: %d of the path's %d vertices reparented", len(out), len(chain))
        return out
