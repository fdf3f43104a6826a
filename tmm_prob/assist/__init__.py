"""tmm_prob.assist (see its modules)."""
