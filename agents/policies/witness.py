"""Track the obstacle sampler's witness: a privileged reference (it reads the env's task), **not a policy**.

``ObstacleLine``'s sampler keeps an obstacle only where a joint path (the *witness*,
:class:`bfr_gym.envs.obstacle_sampler.Witness`) clears every obstacle with the TCP on the path. This drives the
arm along it: ``q̇_n = K (q_w(s) - q) + dq_w/ds · ṡ``, at the path parameter ``s`` of the current step, with
``ṡ`` the path's constant rate. The controller keeps only the self-motion part and its bounds, as for any action.
Whether this succeeds in the simulator tells how far the sampler's certificate (rows 1/24 of the path apart, on
the exact path, ignoring the servo's speed limits) is from a solution; the planner tries it first.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from bfr_gym.envs.observation import SLICES, joint_positions
from bfr_gym.envs.obstacle_line import ObstacleLineEnv
from bfr_gym.errors import ConfigurationError

Observation = NDArray[np.float32]

#: Gain of the pull towards the witness [1/s].
WITNESS_GAIN = 5.0


class WitnessPolicy:
    """Follows the episode's witness (see the module docstring), with SB3's ``predict``.

    Args:
        env: An obstacle env (possibly wrapped); read at every call, so it follows the episode that env is in.
        gain: The pull towards the witness [1/s].
    """

    def __init__(self, env: gym.Env[Any, Any], gain: float = WITNESS_GAIN) -> None:
        base = env.unwrapped
        if not isinstance(base, ObstacleLineEnv):
            raise ConfigurationError(f"WitnessPolicy needs an obstacle env, got {type(base).__name__}")
        self.base, self.gain = base, gain

    def predict(
        self,
        observation: Observation,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Observation, Any]:
        base, witness = self.base, self.base.witness
        if witness is None or base.task is None:
            raise ConfigurationError("WitnessPolicy.predict needs an env after reset")
        obs = np.asarray(observation)
        s = float(obs[SLICES["progress"]][0])
        q = joint_positions(obs, base.lower_limits, base.upper_limits)
        rate = 1.0 / base.task.timing.duration if s < 1.0 else 0.0  # ds/dt [1/s]
        ds = 1.0 / (witness.progress.size - 1)
        here = witness.at(s)
        qdot_n = self.gain * (here - q) + (witness.at(min(1.0, s + ds)) - here) / ds * rate
        action = qdot_n / base.null_space_speed
        return (action / max(1.0, float(np.abs(action).max()))).astype(np.float32), state
