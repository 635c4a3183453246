r"""Dynamics-aware path simplification for our planners' solutions.

OMPL's ``og.PathSimplifier`` (what ``ss.simplifySolution()`` and a
Benchmark with ``simplify=True`` call) joins path states with straight
lines: on a unicycle path it leaves straight segments with interpolated
yaw, on a double-integrator path positions whose velocities no robot
motion connects. :func:`simplify_trajectory` instead shortcuts with the
planners' exact CLF-CBF-QP steering (the machinery of ``path_shortcut``,
:class:`~cbf_ompl.planning.shortcut.PathShortcutter`): walk the path from the goal
and replace the piece between two kept states by an exact steering
trajectory whenever one exists that is shorter; repeat while a pass finds
one. Every piece of the result is an integration of the robot's own
dynamics under inputs the QP chose within the robot's input box, through
the same safety gate as every tree edge, so the result is as drivable and
as safe as the planner's own paths (never longer: a shortcut is taken only
if it is shorter). The output is dense (every integration state).

:class:`GeometricSetup` (what :func:`~cbf_ompl.ompl_edge.setups.make_geometric_setup`
returns) routes ``simplifySolution()`` here when its planner is ours; stock
planners keep OMPL's simplifier (their straight-line paths ignore the
dynamics anyway, see the README).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray
from ompl import geometric as og

from ..planning.shortcut import PathShortcutter
from ..robots import Robot
from ..steering import ExactSteering

__all__ = [
    "GeometricSetup",
    "MAX_PASSES",
    "SimplifiedPath",
    "TreePathPlanner",
    "append_states",
    "planner_path",
    "simplify_planner_path",
    "simplify_planner_solution",
    "simplify_trajectory",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
Edge = tuple[FloatArray, FloatArray, FloatArray]

#: Shortcut passes at most (each walks the whole path once).
MAX_PASSES = 5
# A shortcut must shorten the path by more than this [m] (coarser than the
# tree's COST_EPS: a whole-path pass, not one rewire).
_MIN_GAIN = 1e-9


@runtime_checkable
class TreePathPlanner(Protocol):
    """What simplification reads of a planner: its tree, its reported solution vertex and its exact steering.

    :class:`~cbf_ompl.planning.planner.CBFRRTstar` is one. Declared here, not
    imported, so that this module (which the setups import) does not import
    the planner, which imports the OMPL edge.
    """

    robot: Robot

    def solution_vertex(self) -> int:
        """The vertex the report to the problem definition chose, -1 without a tree."""
        ...

    def tree_parents(self) -> Any:
        """``(V,)`` parent index of each vertex (-1 for the root)."""
        ...

    def tree_states(self) -> Any:
        """``(V, n)`` vertex states."""
        ...

    def edge_trajectory(self, i: int) -> Any:
        """``(states, inputs, durations)`` of vertex ``i``'s edge from its parent; None for the root."""
        ...

    def exact_steering(self, max_steps: int) -> ExactSteering:
        """The planner's exact steering with a step budget."""
        ...

    def get_param(self, key: str) -> Any:
        """A parameter's value."""
        ...


class SimplifiedPath:
    """A simplified path: kept vertex states and the dense edges between them.

    Attributes
    ----------
    vertices
        ``(K, n)`` kept states, start first.
    edges
        ``K - 1`` edges ``(states, inputs, durations)``; edge ``k`` starts
        at ``vertices[k]`` and ends exactly at ``vertices[k + 1]``.
    position_dim
        The robot's ``workspace_dim``: the reference point is the leading
        ``position_dim`` state components (the search tree's contract,
        :mod:`cbf_ompl.planning.reference_point`).
    """

    def __init__(self, vertices: FloatArray, edges: list[Edge], position_dim: int = 2) -> None:
        self.vertices = vertices
        self.edges = edges
        self.position_dim = int(position_dim)

    @property
    def states(self) -> FloatArray:
        """``(L, n)`` dense states of the whole path."""
        return np.vstack([self.vertices[:1], *[e[0][1:] for e in self.edges]])

    @property
    def inputs(self) -> FloatArray:
        """``(L - 1, m)`` physical inputs, ``inputs[i]`` held from state ``i`` to ``i + 1``."""
        m = self.edges[0][1].shape[1] if self.edges else 0
        return np.vstack([np.zeros((0, m)), *[e[1] for e in self.edges]])

    @property
    def durations(self) -> FloatArray:
        """``(L - 1,)`` step durations [s]."""
        return np.concatenate([np.zeros(0), *[e[2] for e in self.edges]])

    def costs(self) -> FloatArray:
        """Cost-to-come of each kept vertex: the reference point's arc length [m]."""
        d = self.position_dim
        arcs = [float(np.linalg.norm(np.diff(e[0][:, :d], axis=0), axis=1).sum()) for e in self.edges]
        return np.concatenate([[0.0], np.cumsum(arcs)])


def _one_pass(path: SimplifiedPath, shortcutter: PathShortcutter, stop: Callable[[], bool] | None) -> SimplifiedPath:
    """One walk of the shortcutter along ``path``; the same path if nothing is shorter."""
    k = len(path.vertices)
    found = shortcutter.shortcuts(np.arange(k), path.vertices, path.costs(), stop)
    if not found:
        return path
    by_vertex = {sc.vertex: sc for sc in found}
    # Rebuild along the walk the shortcutter took: from a shortcut vertex to
    # its new parent, otherwise to the previous vertex.
    keep, edges = [k - 1], []
    j = k - 1
    while j > 0:
        sc = by_vertex.get(j)
        if sc is not None:
            edges.append(sc.edge)
            j = sc.parent
        else:
            edges.append(path.edges[j - 1])
            j -= 1
        keep.append(j)
    keep.reverse()
    edges.reverse()
    return SimplifiedPath(path.vertices[keep], edges, path.position_dim)


def simplify_trajectory(
    path: SimplifiedPath,
    shortcutter: PathShortcutter,
    stop: Callable[[], bool] | None = None,
    max_passes: int = MAX_PASSES,
) -> SimplifiedPath:
    """Shortcut ``path`` with exact steering until a pass finds nothing (or ``max_passes``).

    Parameters
    ----------
    path
        The path to simplify (vertices and exact edges between them).
    shortcutter
        Proposes shortcuts with exact steering (e.g. built on
        :meth:`CBFRRTstar.exact_steering <cbf_ompl.planning.planner.CBFRRTstar.exact_steering>`).
    stop
        Ends the simplification early when it returns True.
    max_passes
        Passes at most.

    Returns
    -------
    SimplifiedPath
        Never longer than ``path``; the same object when nothing was found.
    """
    for _ in range(max_passes):
        if stop is not None and stop():
            break
        shorter = _one_pass(path, shortcutter, stop)
        if shorter is path:
            break
        path = shorter
    return path


def planner_path(planner: TreePathPlanner) -> SimplifiedPath | None:
    """The planner's solution as a :class:`SimplifiedPath`: root to :meth:`solution_vertex`, None without a tree.

    The vertex is the one the report to the problem definition chose (the
    cheapest goal vertex whose path passed the setup's checks, else the
    vertex nearest the problem definition's goal), so simplification never
    starts from a path the planner refused to report, nor aims at the
    scene's goal when the problem definition has another.
    """
    end = int(planner.solution_vertex())
    if end < 0:
        return None
    parents = planner.tree_parents()
    states = planner.tree_states()
    chain = [end]
    while parents[chain[-1]] >= 0:
        chain.append(int(parents[chain[-1]]))
    chain.reverse()
    edges = [planner.edge_trajectory(v) for v in chain[1:]]
    return SimplifiedPath(states[chain], edges, planner.robot.workspace_dim)


def simplify_planner_solution(planner: Any, stop: Callable[[], bool] | None = None) -> FloatArray:
    """Dense states of our planner's best solution after dynamics-aware simplification.

    Uses the planner's own exact steering (its time step, gains, tolerance,
    backend) with its ``shortcut_max_steps`` budget.

    Raises
    ------
    ValueError
        If the planner has no tree (nothing was solved).
    """
    return simplify_planner_path(planner, stop).states


def simplify_planner_path(planner: TreePathPlanner, stop: Callable[[], bool] | None = None) -> SimplifiedPath:
    """As :func:`simplify_planner_solution`, returning the :class:`SimplifiedPath`."""
    path = planner_path(planner)
    if path is None:
        raise ValueError("the planner has no tree: solve first")
    before = float(path.costs()[-1])
    steering = planner.exact_steering(int(planner.get_param("shortcut_max_steps")))
    out = simplify_trajectory(path, PathShortcutter(steering, _MIN_GAIN), stop)
    log.info(
        "dynamics-aware simplification: %d -> %d kept states, %.3f -> %.3f m",
        len(path.vertices),
        len(out.vertices),
        before,
        float(out.costs()[-1]),
    )
    return out


def append_states(path: Any, si: Any, robot: Any, states: FloatArray) -> Any:
    """Append ``(L, n)`` states to an ``og.PathGeometric`` (OMPL states from ``si``); returns the path."""
    for q in states:
        s = si.allocState()
        robot.state_to_ompl(q, s)
        path.append(s)
    return path


def _stop_condition(arg: Any) -> tuple[Callable[[], bool] | None, Any]:
    """``simplifySolution``'s argument (seconds or a PTC) as a stop function."""
    from ompl import base as ob

    if isinstance(arg, ob.PlannerTerminationCondition):
        return (lambda: bool(arg())), arg
    seconds = float(arg)
    if seconds <= 0.0:
        return None, seconds
    deadline = time.perf_counter() + seconds
    return (lambda: time.perf_counter() >= deadline), seconds


class GeometricSetup(og.SimpleSetup):
    """``og.SimpleSetup`` whose ``simplifySolution`` keeps our planners' paths drivable.

    For a solution of :class:`~cbf_ompl.planning.planner.CBFRRTstar`,
    ``simplifySolution(duration=0.0)`` (or with a termination condition)
    replaces the solution path, in place, by the dense result of
    :func:`simplify_planner_path`; a stock planner's solution goes to OMPL's
    own simplifier. Python callers see this method; OMPL's C++ code (its
    Benchmark) calls the C++ one, which :func:`cbf_ompl.instrument_benchmark`
    takes over.
    """

    def simplifySolution(self, arg: Any = 0.0) -> None:  # noqa: N802 - OMPL's name
        """Simplify the current solution (dynamics-aware for our planners)."""
        planner = self.getPlanner()
        if not isinstance(planner, TreePathPlanner) or not self.haveSolutionPath():
            super().simplifySolution(arg)
            return
        stop, _ = _stop_condition(arg)
        t0 = time.perf_counter()
        states = simplify_planner_path(planner, stop).states
        path = self.getSolutionPath()
        path.clear()
        append_states(path, self.getSpaceInformation(), planner.robot, states)
        self._cbf_simplify_time = time.perf_counter() - t0

    def getLastSimplificationTime(self) -> float:  # noqa: N802 - OMPL's name
        """Seconds the last ``simplifySolution`` took."""
        t = getattr(self, "_cbf_simplify_time", None)
        return float(t) if t is not None else float(super().getLastSimplificationTime())
