"""The search planner (an upper-bound reference that sees the simulator)."""

import gymnasium as gym
import numpy as np
import pytest

from agents.evaluation.rollouts import run_episode
from agents.policies.baselines import JointLimitAvoidancePolicy
from agents.policies.feasibility import wrist_reach_check
from agents.policies.planner import SearchPlanner
from agents.policies.plans import PlannerConfig, ReplayPolicy

ENV_ID = "bfr_gym/RandomLine-v3"
#: A training seed on which eq. 13 (a = 0.9, K_n = 10) fails (q7 reaches its limit), found by running the baseline
#: on seeds 0, 1, 2, ...: none of stage 1's eq. 13 variants succeeds; stage 2 (the free deviation rz steered to
#: a corner of its bounds) solves it.
HARD_SEED = 2
#: The first training seed that eq. 13 finishes.
BASELINE_SEED = 1
#: A training seed the planner does not solve within its default budget (q1 ends every attempt).
UNSOLVED_SEED = 87


@pytest.fixture(scope="module")
def planner():
    return SearchPlanner(ENV_ID)


@pytest.fixture(scope="module")
def hard_plan(planner):
    return planner.plan(HARD_SEED)


def test_planner_solves_a_task_the_baseline_fails(planner, hard_plan):
    env = gym.make(ENV_ID)
    assert not run_episode(env, JointLimitAvoidancePolicy.for_env(env), HARD_SEED).success
    assert hard_plan.success and hard_plan.feasible is True
    assert hard_plan.seed == HARD_SEED and hard_plan.rollouts > 1 and hard_plan.steps > len(hard_plan.actions)
    assert hard_plan.actions.dtype == np.float32 and hard_plan.actions.shape[1] == 7
    assert np.all(np.abs(hard_plan.actions) <= 1.0)


def test_replaying_the_plan_gives_the_same_outcome(hard_plan):
    episode = run_episode(gym.make(ENV_ID), ReplayPolicy(hard_plan.actions), HARD_SEED)
    assert episode.success and episode.steps == len(hard_plan.actions)
    assert episode.violations == 0


def test_plans_are_deterministic(planner, hard_plan):
    again = planner.plan(HARD_SEED)
    assert np.array_equal(again.actions, hard_plan.actions)
    assert (again.reason, again.rollouts, again.steps) == (hard_plan.reason, hard_plan.rollouts, hard_plan.steps)


def test_a_baseline_task_takes_one_rollout(planner):
    plan = planner.plan(BASELINE_SEED)
    assert plan.success and plan.rollouts == 1 and plan.reason == "eq. 13 a=0.9 K_n=10"


def test_an_infeasible_task_is_flagged_without_search():
    # RandomLine-v3 rejects lines whose wrist would leave the arm's reach, so no drawn task is infeasible that
    # way; the paper's line with no free axis is (Fig. 1: q4 aborts).
    plan = SearchPlanner("bfr_gym/LineTracking-v2", {"free_axes": "none"}).plan(0)
    assert not plan.success and plan.feasible is False and plan.rollouts == 1
    assert plan.reason.startswith("infeasible") and "q4" in plan.reason


def test_check_never_flags_tasks_some_policy_solved(planner, hard_plan):
    env = gym.make(ENV_ID)
    policy = JointLimitAvoidancePolicy.for_env(env)
    solved = [s for s in range(12) if run_episode(env, policy, s).success] + [HARD_SEED]
    assert len(solved) >= 10
    for seed in solved:
        env.reset(seed=seed)
        assert wrist_reach_check(env)[0] is None, seed


def test_replay_policy_steps_through_the_actions():
    actions = np.arange(14, dtype=np.float32).reshape(2, 7) / 20
    policy = ReplayPolicy(actions)
    obs = np.zeros(62, dtype=np.float32)
    assert np.array_equal(policy.predict(obs)[0], actions[0])
    assert np.array_equal(policy.predict(obs, state="s")[0], actions[1])
    assert np.array_equal(policy.predict(obs)[0], np.zeros(7))  # past the end
    assert np.array_equal(policy.predict(obs, episode_start=np.array([True]))[0], actions[0])


def test_budget_is_respected():
    plan = SearchPlanner(ENV_ID, config=PlannerConfig(step_budget=400)).plan(UNSOLVED_SEED)
    assert not plan.success and plan.feasible is None
    assert plan.steps < 400 + 300 and "budget" in plan.reason
