"""The lookahead residual: a zero residual is the lookahead policy, the extra observation says what lies
ahead, a gate keeps it to where a limit is predicted, and replayed hard tasks are training tasks drawn reproducibly."""

import gymnasium as gym
import numpy as np
import pytest

import bfr_gym  # noqa: F401
from agents.evaluation.rollouts import run_episode
from agents.policies.learned import learned_policy
from agents.policies.lookahead import LookaheadPolicy
from agents.policies.residual import (
    EXTRA_SIZE,
    LookaheadResidualEnv,
    LookaheadResidualPolicy,
    combine,
    gate,
)

ENV = "bfr_gym/RandomLine-v3"


class Constant:
    """A stand-in model with SB3's ``predict``: always the same residual."""

    def __init__(self, residual: float = 0.0) -> None:
        self.residual = residual
        self.seen: list[np.ndarray] = []

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.seen.append(np.asarray(observation))
        return np.full(7, self.residual, dtype=np.float32), None


@pytest.fixture(scope="module")
def env():
    environment = gym.make(ENV)
    yield environment
    environment.close()


def test_a_zero_residual_is_the_lookahead_policy(env):
    reference = run_episode(env, LookaheadPolicy(env), 5, record=True)
    as_policy = run_episode(env, LookaheadResidualPolicy(env, Constant(), 0.5), 5, record=True)
    wrapped = LookaheadResidualEnv(gym.make(ENV))
    as_wrapper = run_episode(wrapped, Constant(), 5, record=True)
    for other in (as_policy, as_wrapper):
        assert other.trajectory is not None and reference.trajectory is not None
        np.testing.assert_array_equal(other.trajectory.q, reference.trajectory.q)
        assert other.success == reference.success


def test_a_residual_changes_the_motion(env):
    reference = run_episode(env, LookaheadPolicy(env), 5, record=True)
    pushed = run_episode(env, LookaheadResidualPolicy(env, Constant(0.5), 0.5), 5, record=True)
    assert reference.trajectory is not None and pushed.trajectory is not None
    steps = min(len(reference.trajectory.q), len(pushed.trajectory.q))
    assert np.abs(reference.trajectory.q[:steps] - pushed.trajectory.q[:steps]).max() > 1e-2


#: Training tasks on which the lookahead predicts no joint margin below 0.1 all episode, and one where it predicts
#: a limit (margin < 0) from the start.
CLEAR_SEED, CRITICAL_SEED = 1, 5


def test_gate_is_zero_above_its_margin_and_one_at_a_predicted_limit():
    np.testing.assert_allclose(gate(np.array([0.5, 0.04, 0.02, 0.01, 0.0, -0.3]), 0.04), [0, 0, 0.5, 0.75, 1, 1])
    np.testing.assert_array_equal(gate(np.array([0.5, -0.3]), 0.0), [1.0, 1.0])


def test_a_gated_residual_acts_only_where_a_limit_is_predicted(env):
    for seed, moved in ((CLEAR_SEED, False), (CRITICAL_SEED, True)):
        reference = run_episode(env, LookaheadPolicy(env), seed, record=True)
        pushed = run_episode(env, LookaheadResidualPolicy(env, Constant(1.0), 0.5, gate_margin=0.05), seed, record=True)
        assert reference.trajectory is not None and pushed.trajectory is not None
        steps = min(len(reference.trajectory.q), len(pushed.trajectory.q))
        difference = np.abs(reference.trajectory.q[:steps] - pushed.trajectory.q[:steps]).max()
        assert (difference > 1e-2) if moved else (difference == 0.0), seed


def test_the_augmented_observation_carries_the_lookahead(env):
    wrapped = LookaheadResidualEnv(gym.make(ENV))
    obs, _ = wrapped.reset(seed=5)
    assert obs.shape == (62 + EXTRA_SIZE,) and wrapped.observation_space.contains(obs)
    plain, info = env.reset(seed=5)
    np.testing.assert_array_equal(obs[:62], plain)
    np.testing.assert_allclose(obs[62:69], LookaheadPolicy(env).predict(plain)[0], atol=1e-7)
    base = env.unwrapped
    _, goal, _, _ = base.task.timing.target(base.task.timing.duration)
    np.testing.assert_allclose(obs[-4:-1], np.clip(goal - np.asarray(info["ee_pos"]), -1, 1), atol=1e-5)
    assert obs[-1] == pytest.approx(base.task.timing.duration / 10.0, abs=1e-6)  # all of the path ahead


def test_combine_clips_residual_and_action():
    prior = np.array([0.9, -0.9, 0, 0, 0, 0, 0], dtype=np.float32)
    action = combine(prior, np.array([5.0, -5.0, 0.2, 0, 0, 0, 0]), 0.5)
    np.testing.assert_allclose(action, [1.0, -1.0, 0.1, 0, 0, 0, 0], atol=1e-7)


def test_residual_cost_is_charged_per_step_on_the_residual_that_acts():
    """Ungated, the whole residual is charged; behind a closed gate (task 3 starts far from its limits) none of
    it, behind a half-open one (task 9) its share."""
    residual = np.full(7, 0.5, dtype=np.float32)
    for gate_margin, seed in ((0.0, 5), (0.05, 3), (0.05, 9)):
        plain = LookaheadResidualEnv(gym.make(ENV), gate_margin=gate_margin)
        costly = LookaheadResidualEnv(gym.make(ENV), residual_cost=2.0, gate_margin=gate_margin)
        plain.reset(seed=seed)
        costly.reset(seed=seed)
        share = costly._scale / costly.scale  # the gate at the reset state
        assert {5: share == 1.0, 3: share == 0.0, 9: 0.0 < share < 1.0}[seed]
        reward = plain.step(residual)[1]
        assert costly.step(residual)[1] == pytest.approx(float(reward) - 2.0 * 0.25 * share**2)


def task_start(env) -> np.ndarray:
    return np.asarray(env.unwrapped.task.timing.path.position(0.0))


def test_hard_tasks_are_replayed_reproducibly():
    pool = [244, 1234]
    first = LookaheadResidualEnv(gym.make(ENV), hard_seeds=pool, hard_fraction=1.0)
    first.reset(seed=0)
    replayed = []
    for _ in range(4):
        first.reset()
        replayed.append(task_start(first))
    reference = gym.make(ENV)
    starts = []
    for seed in pool:
        reference.reset(seed=seed)
        starts.append(task_start(reference))
    assert all(any(np.array_equal(r, s) for s in starts) for r in replayed)
    again = LookaheadResidualEnv(gym.make(ENV), hard_seeds=pool, hard_fraction=0.5)
    other = LookaheadResidualEnv(gym.make(ENV), hard_seeds=pool, hard_fraction=0.5)
    again.reset(seed=7)
    other.reset(seed=7)
    for _ in range(3):
        again.reset()
        other.reset()
        np.testing.assert_array_equal(task_start(again), task_start(other))


def test_a_plain_model_is_used_as_it_is(env):
    model = Constant()
    assert learned_policy(env, model) is model
    model.bfr_config = {"policy": "lookahead", "residual_scale": 0.25}  # type: ignore[attr-defined]
    wrapped = learned_policy(env, model)
    assert isinstance(wrapped, LookaheadResidualPolicy) and wrapped.scale == 0.25
