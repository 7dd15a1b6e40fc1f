"""What the search planner is told and what it returns: its settings, a task's plan and the policy that replays it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

Observation = NDArray[np.float32]


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of :class:`~agents.policies.planner.SearchPlanner` (chosen on training seeds 0-999 and checked on
    validation seeds).

    Attributes:
        variants: Stage 1's eq. 13 ``(a, K_n [1/s])`` pairs, in order.
        target_gain: Gain driving a free deviation towards its target corner [1/s].
        swivel_speeds: Stage 2's self-motion speeds ``c`` along the null vector [rad/s, joint-space norm].
        max_corners: Most corner targets per stage 2 pass (sampled when ``3^k`` is more).
        backtracks: How many steps before a failure the repair restarts [agent steps].
        beam_width: Rollouts kept between repair rounds.
        repairs_per_backtrack: Random steering policies tried per backtrack point.
        step_budget: Env steps per task (all rollouts together); deterministic, unlike time.
        time_budget: Wall-clock cap per task [s], a safety net above ``step_budget``'s usual time.
        repel_distances: Influence distances [m] of the obstacle repulsions tried on the obstacle ids (stage 1 with
            and without a swivel, and in half the repairs).
        feasibility_cells: Cells per free rotation axis in :func:`agents.policies.feasibility.wrist_reach_check`
            (more: tighter).
    """

    variants: tuple[tuple[float, float], ...] = (
        (0.9, 10.0), (0.5, 20.0), (0.0, 3.0), (0.9, 5.0), (0.6, 5.0), (0.85, 10.0), (0.3, 5.0), (0.85, 20.0),
    )  # fmt: skip
    target_gain: float = 5.0
    swivel_speeds: tuple[float, ...] = (0.0, 1.0, -1.0)
    max_corners: int = 27
    backtracks: tuple[int, ...] = (4, 10, 20, 40, 80, 160)
    beam_width: int = 4
    repairs_per_backtrack: int = 8
    step_budget: int = 30_000
    time_budget: float = 60.0
    feasibility_cells: int = 6
    repel_distances: tuple[float, ...] = (0.05, 0.1, 0.2)


@dataclass(frozen=True)
class Plan:
    """The planner's answer for one task.

    Attributes:
        seed: Task seed (``reset(seed=seed)``).
        success: Replaying ``actions`` from that reset succeeds.
        actions: The actions, (T, 7) float32: the successful sequence, else the attempt that got furthest.
        feasible: True when solved, False when provably infeasible for any policy, None when unknown.
        reason: What solved it, what proves it infeasible, or how the search ended.
        rollouts: Rollouts tried (from reset or from a snapshot).
        steps: Env steps taken by all rollouts together.
        seconds: Wall time of :meth:`~agents.policies.planner.SearchPlanner.plan` [s].
    """

    seed: int
    success: bool
    actions: NDArray[np.float32]
    feasible: bool | None
    reason: str
    rollouts: int
    steps: int
    seconds: float


class ReplayPolicy:
    """Replays a plan's actions in order, with stable-baselines3's ``predict`` signature (one episode:
    ``episode_start`` true, or :meth:`reset`, starts again; past the end it returns zeros)."""

    def __init__(self, actions: NDArray[np.floating[Any]]) -> None:
        self.actions = np.asarray(actions, dtype=np.float32).reshape(-1, 7)
        self.index = 0

    def reset(self) -> None:
        self.index = 0

    def predict(
        self, observation: Observation, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[Observation, Any]:
        if episode_start is not None and bool(np.any(episode_start)):
            self.index = 0
        if self.index >= len(self.actions):
            return np.zeros(7, dtype=np.float32), state
        self.index += 1
        return self.actions[self.index - 1].copy(), state
