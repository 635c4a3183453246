"""Planning: the cross-entropy adaptive sampler (and, later, the planner and its tree).

- :mod:`cbf_ompl.planning.density`: the weighted Gaussian KDE of elite
  trajectories and its building blocks;
- :mod:`cbf_ompl.planning.kl`: the divergence between successive estimates
  (the KL stop);
- :mod:`cbf_ompl.planning.cross_entropy_estimator`: the set of goal
  trajectories, elite selection, re-estimation and Algorithm 2's sampling rule;
- :mod:`cbf_ompl.planning.cross_entropy`: the OMPL edge,
  :class:`~cbf_ompl.planning.cross_entropy.CrossEntropySampler` and
  :func:`~cbf_ompl.planning.cross_entropy.install`.
"""
