"""Hyper-parameter sweeps: the search space and results, one trial's process and the Ray workers' setup."""
