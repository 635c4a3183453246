"""The OMPL edge: where numpy states and plain values meet OMPL objects.

- :mod:`cbf_ompl.ompl_edge.setups`: ``og``/``oc`` ``SimpleSetup`` builders for
  a scene and a robot (state space, validity checker, motion validator, goal,
  objective), and OMPL seeding;
- :mod:`cbf_ompl.ompl_edge.propagator`: :class:`~cbf_ompl.ompl_edge.propagator.CbfQpPropagator`,
  the CBF-QP-filtered state propagator of control setups;
- :mod:`cbf_ompl.ompl_edge.space_checks`: whether a space information fits a robot and a scene;
- :mod:`cbf_ompl.ompl_edge.simplify`: a ``SimpleSetup`` whose ``simplifySolution``
  keeps our planners' dense paths drivable;
- :mod:`cbf_ompl.ompl_edge.spacetime` and :mod:`cbf_ompl.ompl_edge.spacetime_checks`:
  moving scenes in ``ob.SpaceTimeStateSpace`` (state access, speed limit,
  horizon; validity at the state's time, forward-in-time motions, the goal
  at any time).

The planners' own OMPL output (planner data, solution paths) is in
:mod:`cbf_ompl.planning.tree_planner`.
"""

from __future__ import annotations

__all__: list[str] = []
