"""Residual learning on top of the lookahead policy: the agent's action is a correction of
:class:`agents.policies.lookahead.LookaheadPolicy`'s ``q̇_n``, and its observation says what lies ahead.

Why: every PPO run from eq. 13 lost success as it trained (agents/policies/README.md), and the switching
trial found the env's observation barely predicts a task's outcome; the lookahead policy (not learned) is
stronger than any learned policy so far. A residual that starts at zero starts at the lookahead's success,
and the extra observation carries exactly what the lookahead computed:

* the lookahead's action (7), its predicted joint margins at each horizon (5 x 7; when horizons coincide
  near the path's end the last row repeats) and its margin slope along the null vector (1, squashed);
* the goal position relative to the TCP (3, [m]) and the remaining path time (1, per 10 s).

The env action is ``clip(lookahead + scale * clip(residual, -1, 1), -1, 1)``. The same code serves
training (:class:`LookaheadResidualEnv`, a wrapper) and evaluation (:class:`LookaheadResidualPolicy`, a
``predict`` on the plain env's observations), so a trained model acts identically in both. Agent side
only: the env ids and their spaces do not change.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Final, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from agents.common import seeds
from agents.policies.lookahead import LookaheadBatch
from bfr_gym.envs.observation import SLICES, joint_positions
from bfr_gym.envs.task import Task
from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.chain import forward_kinematics

FloatArray = NDArray[np.float64]
Observation = NDArray[np.float32]

#: Horizon rows of the predicted margins (LookaheadConfig().horizons has 5).
HORIZON_ROWS: Final = 5
#: Entries added to the env's observation.
EXTRA_SIZE: Final = 7 + HORIZON_ROWS * 7 + 1 + 3 + 1
#: Remaining time is divided by this [s] (RandomLine paths last up to about 10 s).
TIME_SCALE: Final = 10.0
#: The margin slope [1/rad] is squashed by ``tanh(slope / SLOPE_SCALE)``.
SLOPE_SCALE: Final = 5.0


class BatchFeatures:
    """The lookahead prior's actions and the extra observations for many envs of one robot at once
    (:class:`agents.policies.lookahead.LookaheadBatch`: one compiled call for all of them).

    Args:
        env: One of the envs (its robot and action scaling, which all must share).
    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        self.lookahead = LookaheadBatch(env)

    def __call__(self, observations: Observation, tasks: Sequence[Task]) -> tuple[Observation, Observation, FloatArray]:
        """``(prior actions (n, 7), augmented observations (n, SIZE + EXTRA_SIZE), smallest predicted joint
        margins (n,))`` for the envs whose observations (n, SIZE) and current tasks these are."""
        lookahead = self.lookahead
        found = lookahead.analyse(observations, tasks)
        q = joint_positions(observations, lookahead.lower, lookahead.upper)
        tcp = np.array([forward_kinematics(row, lookahead.chain)[0] for row in q])
        progress = np.asarray(observations, dtype=np.float64)[:, SLICES["progress"]][:, 0]
        durations = np.array([task.timing.duration for task in tasks])
        remaining = (durations - progress * durations) / TIME_SCALE
        extra = [
            found.action,
            found.margins[:, :HORIZON_ROWS].reshape(len(tasks), -1),
            np.tanh(found.slope / SLOPE_SCALE)[:, None],
            found.goal - tcp,
            remaining[:, None],
        ]
        augmented = np.clip(np.concatenate([observations, *extra], axis=1), -1.0, 1.0).astype(np.float32)
        return found.action, augmented, found.margins.min(axis=(1, 2))


class LookaheadFeatures:
    """:class:`BatchFeatures` of one ``bfr_gym`` env, from its current task."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        self.batch, self.env = BatchFeatures(env), env.unwrapped

    def __call__(self, observation: Observation) -> tuple[Observation, Observation, float]:
        """``(prior action (7,), augmented observation (SIZE + EXTRA_SIZE,), smallest predicted joint margin)``
        for the env's current state."""
        task = getattr(self.env, "task", None)
        if task is None:
            raise gym.error.ResetNeeded("reset the env before asking for the lookahead's features")
        prior, augmented, margin = self.batch(np.asarray(observation)[None], [task])
        return prior[0], augmented[0], float(margin[0])


def gate(margin: Any, gate_margin: float) -> Any:
    """The residual's share where the lookahead's smallest predicted joint margin is ``margin`` (scalar or
    (n,)): 0 at ``gate_margin`` and above, rising to 1 at a predicted limit (margin 0) and beyond; 1 everywhere
    for ``gate_margin`` 0 (no gate)."""
    if gate_margin <= 0.0:
        return np.ones_like(margin, dtype=np.float64)
    return np.clip((gate_margin - np.asarray(margin, dtype=np.float64)) / gate_margin, 0.0, 1.0)


def terminal_observation(observation: Observation) -> Observation:
    """The augmented observation (SIZE + EXTRA_SIZE,) of an ended episode: nothing lies ahead, so the extra part
    is zero."""
    augmented: Observation = np.clip(np.concatenate([observation, np.zeros(EXTRA_SIZE)]), -1.0, 1.0).astype(np.float32)
    return augmented


def combine(prior: Observation, residual: Any, scale: Any) -> Observation:
    """The env action: ``clip(prior + scale * clip(residual, -1, 1), -1, 1)`` (one env's (7,) or a batch's,
    ``scale`` a number or one per env (n, 1))."""
    correction = np.clip(np.asarray(residual, dtype=np.float64).reshape(np.shape(prior)), -1.0, 1.0)
    action: Observation = np.clip(prior + scale * correction, -1.0, 1.0).astype(np.float32)
    return action


def augmented_space(env: gym.Env[Any, Any]) -> gym.spaces.Box:
    """The observation space of :class:`LookaheadResidualEnv` on ``env``."""
    size = int(np.prod(env.observation_space.shape or (0,))) + EXTRA_SIZE
    return gym.spaces.Box(-1.0, 1.0, (size,), np.float32)


class LookaheadResidualEnv(gym.Wrapper[Observation, Observation, Observation, Observation]):
    """Training wrapper: actions are residuals on the lookahead, observations the augmented ones.

    Args:
        env: A ``bfr_gym`` env (possibly wrapped).
        scale: Residual magnitude at action 1, as a fraction of the joint velocity limits.
        residual_cost: Subtracted per step times ``mean((gate · residual)²)``, the residual that acts: keeps
            corrections that do not pay off at zero (training only; 0 for evaluation).
        hard_seeds: Training seeds to replay (``agents.training.screening``), drawn with probability ``hard_fraction``
            at each unseeded reset; the other unseeded resets draw a fresh training seed. Both draws use one
            generator seeded from the first seeded reset, so a run is reproducible.
        hard_fraction: See ``hard_seeds``.
        gate_margin: The residual acts only where the lookahead predicts a joint margin below this (:func:`gate`;
            0: everywhere).
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        scale: float = 0.5,
        residual_cost: float = 0.0,
        hard_seeds: list[int] | None = None,
        hard_fraction: float = 0.0,
        gate_margin: float = 0.0,
    ) -> None:
        super().__init__(env)
        self.features = LookaheadFeatures(env)
        self.scale, self.residual_cost, self.gate_margin = scale, residual_cost, gate_margin
        self.replay = seeds.TaskReplay(hard_seeds, hard_fraction)
        self.observation_space = augmented_space(env)  # type: ignore[assignment]  # a Box of float32
        self.action_space = gym.spaces.Box(-1.0, 1.0, (7,), np.float32)
        self._prior, self._scale = np.zeros(7, dtype=np.float32), scale

    def _seed_for(self, seed: int | None) -> int | None:
        if seed is not None:
            self.replay.start(seed)
            return seed
        return self.replay.next()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        for attempt in range(10):
            drawn = self._seed_for(seed)
            try:
                obs, info = self.env.reset(seed=drawn, options=options)
                break
            except ConfigurationError:  # RandomLine found no feasible task for a drawn seed: draw another
                if drawn is None or seed is not None or attempt == 9:
                    raise
        augmented = self._observe(obs)
        return augmented, info

    def _observe(self, obs: Observation) -> Observation:
        """The augmented observation; the prior and the residual's scale for the next step."""
        self._prior, augmented, margin = self.features(obs)
        self._scale = self.scale * float(gate(margin, self.gate_margin))
        return augmented

    def step(self, action: Observation) -> tuple[Observation, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(combine(self._prior, action, self._scale))
        if self.residual_cost:
            acting = self._scale / self.scale * np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
            reward = float(reward) - self.residual_cost * float(np.mean(acting**2))
        obs = terminal_observation(obs) if terminated or truncated else self._observe(obs)
        return obs, reward, terminated, truncated, info


class LookaheadResidualPolicy:
    """A trained residual model acting on the plain env's observations (``predict`` as in SB3), e.g. for
    ``scripts/evaluate.py``: one per env, called on that env's observations, as :class:`LookaheadPolicy`.

    Args:
        env: The ``bfr_gym`` env it acts in.
        model: Anything with SB3's ``predict`` taking the augmented observation (a PPO trained on
            :class:`LookaheadResidualEnv`).
        scale: The ``scale`` it was trained with.
        gate_margin: The ``gate_margin`` it was trained with.
    """

    def __init__(self, env: gym.Env[Any, Any], model: Any, scale: float, gate_margin: float = 0.0) -> None:
        self.features, self.model, self.scale, self.gate_margin = LookaheadFeatures(env), model, scale, gate_margin

    def predict(
        self, observation: Observation, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[Observation, Any]:
        prior, augmented, margin = self.features(np.asarray(observation, dtype=np.float32))
        residual, _ = self.model.predict(augmented, deterministic=deterministic)
        return combine(prior, residual, self.scale * float(gate(margin, self.gate_margin))), state
