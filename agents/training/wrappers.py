"""Training-env wrappers of :func:`agents.training.envs.make_training_env`: a reset that draws again when RandomLine
finds no feasible task, and a per-step penalty for steps with a cost. Torch-free, so env-side tests and
workers can use them without it."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym

from bfr_gym.errors import ConfigurationError


class CostPenalty(gym.Wrapper[Any, Any, Any, Any]):
    """Training only: ``reward - penalty`` on every step with ``info["cost"] > 0``."""

    def __init__(self, env: gym.Env[Any, Any], penalty: float) -> None:
        super().__init__(env)
        self.penalty = penalty

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if info.get("cost", 0.0) > 0.0:
            reward = float(reward) - self.penalty
        return obs, reward, terminated, truncated, info


class RetryReset(gym.Wrapper[Any, Any, Any, Any]):
    """Draw again when an unseeded ``reset`` finds no feasible task (RandomLine-v3 gives up after a fixed
    number of draws and raises ``ConfigurationError``; its RNG has moved on, so the next try draws anew).

    A seeded reset is not retried: the same seed would fail the same way.
    """

    def __init__(self, env: gym.Env[Any, Any], attempts: int = 10) -> None:
        super().__init__(env)
        self.attempts = attempts
        #: Resets that needed another try.
        self.retries = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        for attempt in range(self.attempts):
            try:
                return self.env.reset(seed=seed, options=options)
            except ConfigurationError:
                if seed is not None or attempt == self.attempts - 1:
                    raise
                self.retries += 1
        raise AssertionError("unreachable")
