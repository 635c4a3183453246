"""Safe steering: the numpy reference of the paper's local planners and the CBF-QP filter."""

from .cbf_qp import CbfQpFilter, ClassKGains, FilterResult, barrier_constraints, barrier_planes
from .lockstep import ExactSteering, ExploratorySteering, SteeringResult, SteerStatus, Trajectory

__all__ = [
    "CbfQpFilter",
    "ClassKGains",
    "ExactSteering",
    "ExploratorySteering",
    "FilterResult",
    "SteerStatus",
    "SteeringResult",
    "Trajectory",
    "barrier_constraints",
    "barrier_planes",
]
