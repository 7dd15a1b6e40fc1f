"""Policies for the bfr_gym environments, all with stable-baselines3's ``predict`` signature."""

from agents.policies.baselines import JointLimitAvoidancePolicy, ZeroPolicy

__all__ = ["JointLimitAvoidancePolicy", "ZeroPolicy"]
