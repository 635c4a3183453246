"""cbf-ompl: CBF-RRT* and Adaptive CBF-RRT* for OMPL.

Sampling-based planners whose local motions come from control-barrier-
function quadratic programs, so that every tree edge is dynamically feasible
and collision-free by construction, usable beside OMPL's own planners.

The package is numpy inside and OMPL at the edges: robots, barriers, the
QP filter and the lockstep steering work on batched arrays; OMPL states are
created only by the propagator, the setups and the planner's output.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from .app.user_benchmark import instrument_benchmark
from .app.verify import VerifyReport, verify_path
from .exceptions import BackendError, CbfOmplError, ParameterError, SceneError
from .geometry.barriers import Barrier, BarrierSet, HalfPlaneBarrier
from .geometry.builtin_scenes import builtin_scene_names, load_scene
from .geometry.scene import Scene
from .geometry.shapes import Shape
from .geometry.shapes.ellipse import Ellipse, EllipseBarrier
from .planning.planner import CBFRRTstar, GoalTrajectory
from .planning.cross_entropy import CrossEntropySampler
from .planning.density import CrossEntropyDensity
from .ompl_edge.propagator import CbfQpPropagator
from .robots import DoubleIntegrator, OpenLoopPlan, Robot, SingleIntegrator, Unicycle, make_robot, robot_names
from .ompl_edge.setups import make_control_setup, make_geometric_setup
from .steering import (
    CbfQpFilter,
    ClassKGains,
    ExactSteering,
    ExploratorySteering,
    FilterResult,
    SteeringResult,
    SteerStatus,
    Trajectory,
    barrier_constraints,
)

try:
    __version__ = version("cbf-ompl")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"

__all__ = [
    "BackendError",
    "Barrier",
    "BarrierSet",
    "CBFRRTstar",
    "CbfOmplError",
    "CbfQpFilter",
    "CbfQpPropagator",
    "ClassKGains",
    "CrossEntropyDensity",
    "CrossEntropySampler",
    "DoubleIntegrator",
    "Ellipse",
    "EllipseBarrier",
    "ExactSteering",
    "ExploratorySteering",
    "FilterResult",
    "GoalTrajectory",
    "HalfPlaneBarrier",
    "OpenLoopPlan",
    "ParameterError",
    "Robot",
    "Scene",
    "SceneError",
    "Shape",
    "SingleIntegrator",
    "SteerStatus",
    "SteeringResult",
    "Trajectory",
    "Unicycle",
    "VerifyReport",
    "__version__",
    "barrier_constraints",
    "builtin_scene_names",
    "instrument_benchmark",
    "load_scene",
    "make_control_setup",
    "make_geometric_setup",
    "make_robot",
    "robot_names",
    "verify_path",
]
