"""Policies that act on the environments: eq. 13, its lookahead, obstacle repulsion, learned residuals, the planner."""
