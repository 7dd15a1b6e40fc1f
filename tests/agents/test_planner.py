"""The search planner (an upper-bound reference that sees the simulator) and its feasibility check."""

import gymnasium as gym
import numpy as np
import pytest

from agents.baselines import JointLimitAvoidancePolicy
from agents.evaluation import run_episode
from agents.planner import (
    PlannerConfig,
    ReplayPolicy,
    SearchPlanner,
    wrist_distance_bounds,
    wrist_reach_check,
)
from bfr_gym.control.rotations import matrix_from_quat
from bfr_gym.envs.base import BoundedRedundancyEnv

ENV_ID = "bfr_gym/RandomLine-v2"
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


def test_elbow_geometry():
    # |q4| = 120 deg: the triangle shoulder-elbow-wrist with sides 0.4 m and 0.39 m and 60 deg at the elbow.
    reach = gym.make(ENV_ID).unwrapped.reach
    assert reach.exact
    assert np.sqrt(0.4**2 + 0.39**2 - 2 * 0.4 * 0.39 * np.cos(np.pi / 3)) == pytest.approx(reach.elbow_reach[0])
    assert reach.elbow_reach[1] == pytest.approx(0.79)


def test_the_proof_is_not_claimed_for_an_offset_wrist():
    env = gym.make(ENV_ID, robot="panda")
    env.reset(seed=0)
    verdict, why = wrist_reach_check(env)
    assert verdict is None and "not checked" in why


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
    # RandomLine-v2 rejects lines whose wrist would leave the arm's reach, so no drawn task is infeasible that
    # way; the paper's line with no free axis is (Fig. 1: q4 aborts).
    plan = SearchPlanner("bfr_gym/LineTracking-v1", {"free_axes": "none"}).plan(0)
    assert not plan.success and plan.feasible is False and plan.rollouts == 1
    assert plan.reason.startswith("infeasible") and "q4" in plan.reason


def test_constructed_infeasible_case_is_flagged():
    # The paper's line with no free axis: the wrist passes 0.38 m from the shoulder (Fig. 1: q4 aborts).
    env = gym.make("bfr_gym/LineTracking-v1", free_axes="none")
    env.reset(seed=0)
    feasible, why = wrist_reach_check(env)
    assert feasible is False and "wrist centre" in why


@pytest.mark.parametrize("free_axes", ["ry", "full"])
def test_check_leaves_solved_line_tracking_tasks_alone(free_axes):
    env = gym.make("bfr_gym/LineTracking-v1", free_axes=free_axes)
    assert run_episode(env, JointLimitAvoidancePolicy.for_env(env), 0).success
    assert wrist_reach_check(env)[0] is None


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


def _rotation(vector):
    """Rotation matrix of a rotation vector (3,) [rad] (Rodrigues), independent of the planner's code."""
    angle = np.linalg.norm(vector)
    if angle < 1e-15:
        return np.eye(3)
    x, y, z = vector / angle
    skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * skew + (1.0 - np.cos(angle)) * skew @ skew


@pytest.mark.parametrize("seed", [HARD_SEED, 86, 34])  # free axes rz; z, rx, ry; x, y, rx, ry, rz
def test_distance_bounds_contain_every_sampled_pose(seed):
    env = gym.make(ENV_ID)
    env.reset(seed=seed)
    base = env.unwrapped
    assert isinstance(base, BoundedRedundancyEnv)
    task, rng = base.task, np.random.default_rng(seed)
    offset = 0.078 + 0.12  # the default tool
    for t in np.linspace(0.0, task.timing.duration, 7):
        far, near = wrist_distance_bounds(base, float(t))
        s, p_d, quat_d, _ = task.timing.target(float(t))
        rotation, frame = matrix_from_quat(quat_d), task.region.frame(s)
        half = np.full(6, 1e-3)
        lower, upper = task.region.bounds(s, float(t))
        half[task.region.indices] = np.maximum(-lower, upper)
        samples = rng.uniform(-1.0, 1.0, size=(3000, 6))
        samples[:64] = np.sign(samples[:64])  # box vertices too
        distances = []
        for deviation in samples * half:
            tool = _rotation(frame @ deviation[3:]) @ rotation
            wrist = p_d + frame @ deviation[:3] - offset * tool[:, 2]
            distances.append(np.linalg.norm(wrist - np.array([0.0, 0.0, 0.3105])))
        assert near <= min(distances) and max(distances) <= far
        assert far - max(distances) < 0.02  # and tight enough to prove something
