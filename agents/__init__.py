"""Policies for the bfr_gym environments, all with stable-baselines3's ``predict`` signature."""
