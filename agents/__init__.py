"""Policies, training, evaluation and tooling around the bfr_gym environments, one subpackage per concern."""

from agents.policies.baselines import JointLimitAvoidancePolicy, ZeroPolicy

__all__ = ["JointLimitAvoidancePolicy", "ZeroPolicy"]
