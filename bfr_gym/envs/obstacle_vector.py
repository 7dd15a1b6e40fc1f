"""``bfr_gym/ObstacleLine-v3``'s native vector env: the compiled step of :class:`~bfr_gym.envs.vector.NativeVectorEnv`,
then each sub-env's own obstacle check.

Every sub-env has its own obstacles in its own MuJoCo model, so the contact check runs per sub-env (on its model,
as the single env's plant runs it) instead of in the one shared model of :class:`~bfr_gym.envs.contacts.ContactBatch`,
and the obstacle entries of the observation and info come from the single env's
:meth:`~bfr_gym.envs.obstacle_line.ObstacleLineEnv.obstacle_terms`: the same numbers as ``gymnasium.make(id)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from bfr_gym.envs.obstacle_line import ObstacleLineEnv
from bfr_gym.envs.vector import BoolArray, NativeVectorEnv


class ObstacleVectorEnv(NativeVectorEnv):
    """:class:`NativeVectorEnv` for :class:`ObstacleLineEnv` (same arguments)."""

    def __init__(self, entry_point: str | type[ObstacleLineEnv], num_envs: int, **kwargs: Any) -> None:
        super().__init__(entry_point, num_envs, **kwargs)
        if not all(isinstance(env, ObstacleLineEnv) for env in self._envs):
            raise TypeError(f"ObstacleVectorEnv needs ObstacleLineEnv sub-envs, got {type(self._envs[0]).__name__}")
        self._contacts = None  # the obstacles differ per sub-env: each checks its own model (NativeVectorEnv._collide)

    def _observe(
        self, active: BoolArray, kernel_obs: NDArray[np.float32], infos: dict[str, Any]
    ) -> NDArray[np.float32]:
        n, width = self.num_envs, int(kernel_obs.shape[-1])
        rows = np.flatnonzero(active)
        obs = np.empty((rows.size, self._obs[0].size), dtype=np.float32)
        clearance, contact = np.zeros(n), np.zeros(n, dtype=np.bool_)
        for i, k in enumerate(rows.tolist()):
            env = self._envs[k]
            assert isinstance(env, ObstacleLineEnv)
            features, clearance[k], contact[k] = env.obstacle_terms()
            obs[i, :width], obs[i, width:] = kernel_obs[k], features
        infos["bound_cost"] = infos["cost"].copy()
        infos["cost"] = np.where(contact, 1.0, infos["cost"])
        infos["clearance"], infos["obstacle_contact"] = clearance, contact
        infos.update({f"_{key}": np.ones(n, dtype=np.bool_) for key in ("bound_cost", "clearance", "obstacle_contact")})
        return obs


def obstacle_line(num_envs: int, **kwargs: Any) -> ObstacleVectorEnv:
    """``bfr_gym/ObstacleLine-v3``'s vector entry point."""
    return ObstacleVectorEnv("bfr_gym.envs.obstacle_line:ObstacleLineEnv", num_envs, **kwargs)


__all__ = ["ObstacleVectorEnv", "obstacle_line"]
