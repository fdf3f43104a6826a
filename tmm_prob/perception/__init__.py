"""tmm_prob.perception (see its modules)."""
