"""PPO training: its configuration, training and vector envs, logging, the best model, task screening."""
