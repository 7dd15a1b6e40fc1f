"""Evaluation of policies on held-out tasks: rollouts, statistics, the report and figures, attacks on the guarantee."""
