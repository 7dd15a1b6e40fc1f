"""How a step and an episode turned out, read from ``info``: what rollouts, the planner, screening and attacks share."""

from __future__ import annotations

from typing import Any


def bound_cost(info: dict[str, Any]) -> float:
    """The path-bound part of a step's cost: ``info["cost"]``, less the collision the obstacle ids add to it."""
    return float(info.get("bound_cost", info["cost"]))


def end_reason(info: dict[str, Any], terminated: bool) -> str:
    """Why an episode ended, from its last ``info`` (``terminated``: False when the time limit cut it)."""
    if info.get("is_success"):
        return "success"
    if info.get("joint_limit_reached", -1) >= 0:
        return f"q{info['joint_limit_reached']} at its limit"
    if info.get("bound_stop"):
        return "stopped at a bound or the tracking tolerance"
    if info.get("collision"):
        return "collision"
    return "goal missed" if terminated else "time limit"
