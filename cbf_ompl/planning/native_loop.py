r"""The planner iteration in the native core, behind :class:`~cbf_ompl.planning.planner.CBFRRTstar`.

:func:`native_loop` wraps the core's ``Planner<Robot>``
(``cbf_ompl/native/src/plan/planner.hpp``) for a planner whose exploratory
and exact steering both run in the core (:func:`cbf_ompl.native.steering.native_core`),
or returns None, and the planner keeps :class:`~cbf_ompl.planning.growth.ReferenceLoop`.

The core samples for itself (the goal disc or ball with probability ``goal_bias``,
otherwise uniform in :func:`~cbf_ompl.planning.growth.sample_box`), with its own
generator (xoshiro256**) seeded from the planner's OMPL-seeded one. The
adaptive variant's non-goal samples come from its sampler's
``sample_array`` instead, in batches queued in the core: 8 samples after
every change of the sampler's law, doubling up to 256 while it stays the
same. The batch is dropped when the law changes (in the sampler's
``"persistent"`` mode when it re-estimates or freezes, in the other modes at
every new goal trajectory), so every sample the tree uses follows the law of
its moment, as in the reference loop; and the batch sizes depend only on the
iterations, so the same seed still gives the same tree.

The planner's own cross-entropy sampler runs in the core instead
(:class:`~cbf_ompl.planning.native_cross_entropy.NativeCrossEntropy`): the
core draws each non-goal sample from it and adds each new goal leaf's path to
it, and nothing is queued.

**Time.** Every vertex carries its arrival time (``SearchTree.times``: the
root at 0, a child at its parent's time plus its edge's durations summed one
by one), and every steering from a vertex starts at that vertex's time
(``Steerer::set_time``). With ``cost="arrival_time"`` a vertex's cost is
that time. A rewire or shortcut re-times the reparented vertex's whole
subtree; in a scene with moving obstacles it is accepted only when every
edge of the re-timed subtree passes the exact gate again at its new times,
and refused unchecked when the subtree has more than
``retime_max_subtree`` vertices (``plan/retime.hpp``; the counts are in
:attr:`NativeLoop.retime_counts`). Static scenes check nothing: their trees
are those grown without times, bit for bit.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from .cross_entropy import CrossEntropySampler
from .native_cross_entropy import NativeCrossEntropy
from .growth import GrowthConfig, Slice, sample_box
from ..robots import Robot
from ..geometry.scene import Scene
from ..steering import ExactSteering, ExploratorySteering
from .tree import RETIME_KEYS, SearchTree
from ..native import _core
from ..native.steering import exact_options

__all__ = [
    "NativeLoop",
    "native_loop",
]

#: Core steering class -> its planner class.
_PLANNERS = {
    _core.SingleIntegratorSteering: _core.SingleIntegratorPlanner,
    _core.UnicycleSteering: _core.UnicyclePlanner,
    _core.DoubleIntegratorSteering: _core.DoubleIntegratorPlanner,
    _core.SingleIntegrator3DSteering: _core.SingleIntegrator3DPlanner,
    _core.Unicycle3DSteering: _core.Unicycle3DPlanner,
    _core.DoubleIntegrator3DSteering: _core.DoubleIntegrator3DPlanner,
}
_END = _core.SLICE_END

_FIRST_BATCH, _LARGEST_BATCH = 8, 256


def _config(
    explore: ExploratorySteering,
    exact: ExactSteering,
    robot: Robot,
    scene: Scene,
    growth: GrowthConfig,
    queued: bool,
    shortcut_max_steps: int | None = None,
    shortcut_share: float = math.inf,
) -> Any:
    cfg = _core.PlannerConfig()
    for name in ("range", "rewire_factor", "goal_bias", "goal_extension_range", "goal_any_vertex", "rewire", "ext_to_goal",
                 "min_extension"):
        setattr(cfg, name, getattr(growth, name))
    cfg.queued_samples = queued
    cfg.explore_max_steps = explore.max_steps
    cfg.explore_hold_steps, cfg.explore_hold_progress = explore.hold_steps, explore.hold_progress
    cfg.exact = exact_options(exact)
    low, high = sample_box(robot, scene, growth.velocity_sample_fraction)
    cfg.sample_low, cfg.sample_high = low.tolist(), high.tolist()
    # The problem definition's goal (GrowthConfig.goal), not the scene's.
    cfg.goal = [float(g) for g in growth.goal.center]
    cfg.goal_radius = float(growth.goal.inner_radius)
    # Step 9 in the core (plan/shortcut.hpp): the exact steering's options with their own step budget.
    cfg.path_shortcut = shortcut_max_steps is not None
    if shortcut_max_steps is not None:
        cfg.shortcut_max_steps = int(shortcut_max_steps)
        cfg.shortcut_share = float(shortcut_share)
    cfg.informed_fraction = float(growth.informed_fraction)
    cfg.goal_edge_cut = bool(growth.goal_edge_cut)
    cfg.cost = int(_core.COST_KIND[growth.cost])
    cfg.retime_max_subtree = int(growth.retime_max_subtree)
    return cfg


def _sampling_law(sampler: Any) -> tuple[int, bool] | None:
    """What fixes the law of the sampler's next draws, or None when it may change with any new trajectory.

    In the cross-entropy sampler's ``"persistent"`` mode a draw depends only on
    the current estimate, which changes only when it re-estimates (its
    ``adaptations`` count) or freezes; its ``"literal"`` and ``"paper"`` modes
    read :math:`|\\mathcal{G}|` at every draw.
    """
    if not isinstance(sampler, CrossEntropySampler) or sampler.estimator.mode != "persistent":
        return None
    estimator = sampler.estimator
    return int(estimator.adaptations), bool(estimator.converged)


class NativeLoop:
    """The core's planner over ``tree``; the same interface as :class:`~cbf_ompl.planning.growth.ReferenceLoop`.

    Parameters
    ----------
    tree
        The planner's tree (the core works on it in place).
    explore, exact
        Steering objects whose ``core`` is set, of the same robot class.
    robot, scene, config
        The robot, the scene and the iteration's parameters.
    seed
        Seed of the core's generator.
    sampler
        The adaptive sampler: a :class:`~cbf_ompl.planning.native_cross_entropy.NativeCrossEntropy`
        (drawn from in the core), another object with ``sample_array`` (queued), or None.
    shortcut_max_steps
        None: no path shortcutting; else the core shortcuts the best path
        after every improvement (``path_shortcut``), with exact steering of
        this step budget.
    shortcut_share
        The walks' steering steps per steering step of the iterations
        (``shortcut_share``; infinity: no budget).
    """

    def __init__(
        self,
        tree: SearchTree,
        explore: ExploratorySteering,
        exact: ExactSteering,
        robot: Robot,
        scene: Scene,
        config: GrowthConfig,
        seed: int,
        sampler: Any = None,
        shortcut_max_steps: int | None = None,
        shortcut_share: float = math.inf,
    ) -> None:
        cls = _PLANNERS[type(explore.core)]
        in_core = isinstance(sampler, NativeCrossEntropy)
        cfg = _config(explore, exact, robot, scene, config, sampler is not None and not in_core, shortcut_max_steps,
                      shortcut_share)
        self._core = cls(tree.native, explore.core, exact.core, cfg, int(seed))
        #: Whether the core feeds the sampler its goal leaves (the shell then must not).
        self.feeds_sampler = in_core
        if in_core:
            self._core.set_cross_entropy(sampler.core)
        self._sampler = sampler
        self._batch = _FIRST_BATCH
        self._law = _sampling_law(sampler)
        self._rewires = 0
        self._qp_solves = 0
        self._short = 0
        self._informed = 0
        self._held = 0
        self._tree = tree
        self._retime = dict.fromkeys(RETIME_KEYS, 0)

    @property
    def shortcuts(self) -> int:
        """Vertices the core's path shortcutting has reparented on this tree."""
        return int(self._core.shortcuts)

    def sampler_changed(self) -> None:
        """:math:`\\mathcal{G}` changed: drop the queued samples unless they still follow the sampler's law."""
        if self.feeds_sampler:
            return  # nothing queued: the core draws each sample when it needs it
        key = _sampling_law(self._sampler)
        if key is not None and key == self._law:
            return
        self._law = key
        self._core.clear_samples()
        self._batch = _FIRST_BATCH

    def _refill(self) -> None:
        rows = np.ascontiguousarray(self._sampler.sample_array(self._batch), dtype=np.float64)
        self._core.push_samples(rows.reshape(self._batch, -1))
        self._batch = min(2 * self._batch, _LARGEST_BATCH)

    def run(self, max_iterations: int, seconds: float, stop: Any = None) -> Slice:
        """Whole iterations until ``max_iterations``, ``seconds``, ``stop``, or one that found a solution.

        ``stop`` (OMPL's termination condition or any callable) is polled by
        the core inside iterations too, at most every 2 ms (every 128
        steering steps and before every choose-parent and rewire row): an
        iteration of a map scene's many barriers or many long near rows would
        otherwise run tens of milliseconds past it. Once it returns True the
        iteration ends early but consistently (see ``Planner::run`` in
        ``plan/planner.hpp``) and so does the slice. While it returns False
        the tree is the one grown without it.
        """
        core = self._core
        t_end = time.perf_counter() + seconds
        out = Slice(0, [], 0, 0)
        while out.iterations < max_iterations:
            before = core.iterations
            done, end, solutions = core.run(
                max_iterations - out.iterations, max(0.0, t_end - time.perf_counter()), stop
            )
            # Python ints at once (tolist), not a numpy scalar per entry.
            shift = out.iterations - before
            out.solutions.extend((v, shift + it, n) for v, it, n in solutions.tolist())
            # The core's path_shortcut walks of these iterations (plan/shortcut.hpp).
            out.shortcuts.extend((v, shift + it, n) for v, it, n in core.take_shortcut_events().tolist())
            out.iterations += int(done)
            if end != _END["NEED_SAMPLES"]:
                break
            self._refill()
        out.rewires, self._rewires = core.rewires - self._rewires, core.rewires
        out.qp_solves, self._qp_solves = core.qp_solves - self._qp_solves, core.qp_solves
        out.short_extensions, self._short = core.short_extensions - self._short, core.short_extensions
        out.informed, self._informed = core.informed_samples - self._informed, core.informed_samples
        out.held_steerings, self._held = core.held_steerings - self._held, core.held_steerings
        # Kept on the tree, which outlives this loop when a parameter change rebuilds it.
        for key in RETIME_KEYS:
            now = int(getattr(core, key))
            self._tree.retime_counts[key] += now - self._retime[key]
            self._retime[key] = now
        return out

    @property
    def retime_counts(self) -> dict[str, int]:
        """The rewire rule's counters of this loop's core planner.

        ``retime_checks``, ``retime_edges``, ``retime_refusals`` and
        ``retime_cap_refusals`` (``native/src/plan/retime.hpp``).
        """
        return {key: int(getattr(self._core, key)) for key in RETIME_KEYS}

    @property
    def core(self) -> Any:
        """The core's ``Planner<Robot>`` (for tests: ``_core._testing.set_timed_gate``)."""
        return self._core


def native_loop(
    tree: SearchTree,
    explore: ExploratorySteering,
    exact: ExactSteering,
    robot: Robot,
    scene: Scene,
    config: GrowthConfig,
    seed: int,
    sampler: Any = None,
    shortcut_max_steps: int | None = None,
    shortcut_share: float = math.inf,
) -> NativeLoop | None:
    """A :class:`NativeLoop`, or None when a steering object runs on the reference path.

    Both steering objects must be on the core, with the same core class (the
    exact-steering robot may have other parameters, e.g. the paper's CLF).

    Raises
    ------
    SceneError
        For a scene with moving obstacles while the core's steering has no
        time-aware gate (``_core.TIMED_GATE`` false): the core would plan the
        obstacles as standing still.
    """
    if scene.is_moving and not _core.TIMED_GATE:
        # Without the steering's time-aware gate the core would plan the obstacles standing still.
        scene.require_static("the core planner loop (its steering has no time-aware gate yet, _core.TIMED_GATE)")
    if explore.core is None or exact.core is None or type(explore.core) is not type(exact.core):
        return None
    if type(explore.core) not in _PLANNERS or tree.workspace_dim != explore.core.workspace_dim:
        return None
    return NativeLoop(tree, explore, exact, robot, scene, config, seed, sampler, shortcut_max_steps, shortcut_share)
