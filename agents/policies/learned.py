"""A trained PPO archive made ready to act on an env's own observations, whichever residual it was trained as."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from agents.policies.obstacle_residual import RepulsionResidualPolicy
from agents.policies.residual import LookaheadResidualPolicy
from agents.policies.swivel_residual import SwivelResidualPolicy


def learned_policy(env: gym.Env[Any, Any], model: Any) -> Any:
    """``model`` ready to act on ``env``'s own observations: a PPO trained with policy 'lookahead' (its
    settings travel in the archive, ``bfr_config``) inside :class:`LookaheadResidualPolicy`, one with policy
    'repulsion' inside :class:`RepulsionResidualPolicy`, one with 'swivel' inside :class:`SwivelResidualPolicy`, any
    other as it is."""
    settings = getattr(model, "bfr_config", None)
    if isinstance(settings, dict) and settings.get("policy") == "lookahead":
        scale, gate_margin = float(settings["residual_scale"]), float(settings.get("residual_gate", 0.0))
        return LookaheadResidualPolicy(env, model, scale, gate_margin)
    if isinstance(settings, dict) and settings.get("policy") == "repulsion":
        return RepulsionResidualPolicy(env, model, float(settings["residual_scale"]))
    if isinstance(settings, dict) and settings.get("policy") == "swivel":
        return SwivelResidualPolicy(env, model, float(settings["residual_scale"]))
    return model
