"""The times of a run's solution path and its checks at those times (moving scenes).

:func:`solution_times` gives the time [s] from the start of every state of
:func:`cbf_ompl.app.plan.solution_states` (the ``"times"`` of ``plan --json``);
:func:`timed_checks` checks a moving scene's path at those times.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from ompl import control as oc

from ..geometry.scene import Scene
from ..ompl_edge.control_path import control_times
from ..ompl_edge.spacetime import StateReader, is_space_time, path_times, state_time, verify_at_times
from ..robots import Robot
from .metrics import path_metrics
from .planners import PlannerSpec

__all__ = ["METRIC_KEYS", "solution_times", "timed_checks", "timed_control"]

FloatArray = NDArray[np.float64]

#: Path metrics of the record (cbf_ompl.app.metrics.PathMetrics fields, same names).
METRIC_KEYS = ("smoothness", "total_turning", "max_curvature", "clearance")


def _finite_or_none(value: Any) -> float | None:
    if value is None:
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def timed_control(setup: Any, spec: PlannerSpec) -> bool:
    """Whether the run is in a moving scene's control setup (space-time states in an ``oc.SimpleSetup``).

    Every planner's path is then its reported ``oc.PathControl``, states and
    times read from it: our planner's control path may run later than its
    tree (:mod:`cbf_ompl.ompl_edge.control_path`), and what it reported is
    what OMPL checked.
    """
    return spec.kind == "control" and is_space_time(setup.getStateSpace())


def solution_times(setup: Any, planner: Any, spec: PlannerSpec) -> FloatArray | None:
    """The time [s] from the start of every state :func:`~cbf_ompl.app.plan.solution_states` gives, or None.

    Our planners: from the dense solution's step durations (the sequential
    sums of :func:`~cbf_ompl.ompl_edge.spacetime.path_times`); control paths:
    from ``getControlDurations()`` of the interpolated path (one propagation
    step per state); in a moving scene's control setup (:func:`timed_control`,
    ours too) and for stock geometric planners in space-time: each state's
    time component. Stock geometric planners on a static
    scene return straight-line paths without durations: None (no times).
    """
    if not setup.haveSolutionPath():
        return np.zeros(0)
    if spec.ours and not timed_control(setup, spec):
        trajectory = planner.solution_trajectory()
        return np.zeros(0) if trajectory is None else path_times(trajectory[2])
    path = setup.getSolutionPath()
    if spec.kind == "control":
        path = oc.PathControl(path)
        path.interpolate()
        if timed_control(setup, spec):
            return control_times(setup.getSpaceInformation(), path)
        return path_times([float(d) for d in path.getControlDurations()])
    if is_space_time(setup.getStateSpace()):
        reader = StateReader(setup.getStateSpace())
        return np.array([state_time(reader(path.getState(i))) for i in range(path.getStateCount())], dtype=float)
    return None


def timed_checks(states: FloatArray, scene: Scene, robot: Robot, times: FloatArray | None) -> dict[str, Any]:
    """The checks of a path on a moving scene, at its times; the static clearance is None."""
    if times is None:
        # Only stock planners without space-time have no times, and they refuse moving scenes.
        scene.require_static("a path check without times")
    bad_states, bad_segments, min_value = verify_at_times(scene, robot, states, times)
    metrics = path_metrics(states, scene.snapshot(0.0), robot=robot)
    out: dict[str, Any] = {"min_barrier": min_value, "unsafe_states": bad_states, "unsafe_segments": bad_segments}
    for key in METRIC_KEYS:
        value = getattr(metrics, key)
        out[key] = None if key == "clearance" else _finite_or_none(value)
    return out
