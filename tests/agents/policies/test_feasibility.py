"""The infeasibility proof (agents.policies.feasibility): sound on solved tasks, proves the paper's failure."""

import gymnasium as gym
import numpy as np
import pytest

from agents.evaluation.rollouts import run_episode
from agents.policies.baselines import JointLimitAvoidancePolicy
from agents.policies.feasibility import wrist_distance_bounds, wrist_reach_check
from bfr_gym.control.rotations import matrix_from_quat
from bfr_gym.envs.base import BoundedRedundancyEnv

ENV_ID = "bfr_gym/RandomLine-v3"
#: Training seeds with free axes rz; z, rx, ry; x, y, rx, ry, rz.
SEEDS = [2, 86, 34]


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


def test_constructed_infeasible_case_is_flagged():
    # The paper's line with no free axis: the wrist passes 0.38 m from the shoulder (Fig. 1: q4 aborts).
    env = gym.make("bfr_gym/LineTracking-v2", free_axes="none")
    env.reset(seed=0)
    feasible, why = wrist_reach_check(env)
    assert feasible is False and "wrist centre" in why


@pytest.mark.parametrize("free_axes", ["ry", "full"])
def test_check_leaves_solved_line_tracking_tasks_alone(free_axes):
    env = gym.make("bfr_gym/LineTracking-v2", free_axes=free_axes)
    assert run_episode(env, JointLimitAvoidancePolicy.for_env(env), 0).success
    assert wrist_reach_check(env)[0] is None


def _rotation(vector):
    """Rotation matrix of a rotation vector (3,) [rad] (Rodrigues), independent of the proof's code."""
    angle = np.linalg.norm(vector)
    if angle < 1e-15:
        return np.eye(3)
    x, y, z = vector / angle
    skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * skew + (1.0 - np.cos(angle)) * skew @ skew


@pytest.mark.parametrize("seed", SEEDS)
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
