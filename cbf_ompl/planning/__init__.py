"""Planning: CBF-RRT* and its parts, numpy inside and OMPL only where the planner meets it.

- :mod:`cbf_ompl.planning.planner`: :class:`~cbf_ompl.planning.planner.CBFRRTstar`
  (lifecycle and the solve loop over slices of iterations) and
  :mod:`cbf_ompl.planning.parameters` (its parameter table and checks);
- :mod:`cbf_ompl.planning.growth`: the steps of one iteration and the Python
  reference loop (the native loop is :mod:`cbf_ompl.planning.native_loop`);
- :mod:`cbf_ompl.planning.tree`: the search tree (native storage and queries);
- :mod:`cbf_ompl.planning.tree_planner`: the planner's OMPL output;
- :mod:`cbf_ompl.planning.shortcut`: optional path shortcutting;
- :mod:`cbf_ompl.planning.presets`: the ``paper`` preset and the documented deviations;
- :mod:`cbf_ompl.planning.exact_planner`: the paper's CLF-CBF-QP exact motion planner;
- :mod:`cbf_ompl.planning.adaptive_sampling`: how the planner finds and asks its adaptive sampler;
- :mod:`cbf_ompl.planning.density`: the weighted Gaussian KDE of elite
  trajectories and its building blocks;
- :mod:`cbf_ompl.planning.kl`: the divergence between successive estimates
  (the KL stop);
- :mod:`cbf_ompl.planning.cross_entropy_estimator`: the set of goal
  trajectories, elite selection, re-estimation and Algorithm 2's sampling rule;
- :mod:`cbf_ompl.planning.cross_entropy`: the OMPL edge of the sampler,
  :class:`~cbf_ompl.planning.cross_entropy.CrossEntropySampler` and
  :func:`~cbf_ompl.planning.cross_entropy.install`.
"""
