r"""Safe steering: the paper's exploratory and exact local motion planners, numpy reference.

Both planners integrate the robot under a QP safety filter, many
(start, target) pairs in lockstep, every step through the safety gate:

- :class:`ExploratorySteering` (``ExpLPlanning``) tracks the open-loop
  control :math:`u_{OL}` towards a target through the CBF-QP for the
  open-loop horizon; the trajectory ends wherever it ends, safely.
- :class:`ExactSteering` (``ExtLPlanning``) runs the CLF-CBF-QP towards a
  target with a step budget; it succeeds only if it ends within a tolerance
  of the target.

Where the native core implements the robot, the barriers and the QP
backend, both run there (:mod:`cbf_ompl.native.steering`); this package is
the readable specification, the path for robots and barriers written in
Python, and the core's test oracle.

Modules: :mod:`~cbf_ompl.steering.settings` (:class:`SteeringSettings`, the
one place of every steering default and check; :class:`ClassKGains`),
:mod:`~cbf_ompl.steering.result` (:class:`SteerStatus`, :class:`Trajectory`,
:class:`SteeringResult`), :mod:`~cbf_ompl.steering.cbf_qp` (the HOCBF rows
and :class:`CbfQpFilter`, which solves through the QP backends of
:mod:`cbf_ompl.qp`), :mod:`~cbf_ompl.steering.lockstep` (the shared
integrator and the safety gate), :mod:`~cbf_ompl.steering.exploratory` and
:mod:`~cbf_ompl.steering.exact`.

The reference path works for any workspace dimension (the robot's
``workspace_dim``; the built-in robots in 2-D and 3-D) and keeps no fast
paths of its own: it is the plain oracle the native core is compared with.
"""

from .cbf_qp import CbfQpFilter, FilterResult, barrier_constraints, barrier_planes
from .exact import ExactSteering
from .exploratory import ExploratorySteering
from .result import SteeringResult, SteerStatus, Trajectory
from .settings import DEFAULT_STEERING, ClassKGains, SteeringSettings

__all__ = [
    "CbfQpFilter",
    "ClassKGains",
    "DEFAULT_STEERING",
    "ExactSteering",
    "ExploratorySteering",
    "FilterResult",
    "SteerStatus",
    "SteeringResult",
    "SteeringSettings",
    "Trajectory",
    "barrier_constraints",
    "barrier_planes",
]
