"""tmm_prob.sim (see its modules)."""
