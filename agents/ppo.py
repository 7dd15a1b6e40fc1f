"""The former module of :class:`agents.training.ppo.ResidualPolicy`, kept so that saved archives still load.

A stable-baselines3 ``.zip`` of a PPO with ``policy = "residual"`` stores its policy class by module path;
those saved before the training modules moved to :mod:`agents.training` name ``agents.ppo.ResidualPolicy``.
"""

from agents.training.ppo import ResidualPolicy

__all__ = ["ResidualPolicy"]
