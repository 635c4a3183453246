"""Planning: the cross-entropy adaptive sampler (and, later, the planner and its tree)."""
