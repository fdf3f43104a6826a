"""tmm_prob.human (see its modules)."""
