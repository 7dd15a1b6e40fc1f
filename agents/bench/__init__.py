"""Speed measurements of the controller, the environments and PPO training, for scripts/bench.py."""
