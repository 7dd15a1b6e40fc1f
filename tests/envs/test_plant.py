"""The plants: the dynamic one keeps the simulated joints within the robot's limits; both save and load."""

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import bfr_gym
from bfr_gym.envs.mujoco_calls import with_contact_count
from bfr_gym.envs.plant import DynamicPlant
from bfr_gym.robot.mjcf import lwr4_mjcf


@pytest.mark.parametrize("env_id", bfr_gym.ENV_IDS)
def test_dynamic_plant_never_exceeds_joint_speed_or_position_limits_under_bang_bang(env_id):
    """Alternating full-speed self-motion once drove real joint speeds to 2x their limits."""
    env = gym.make(env_id, plant="dynamic")
    robot = env.unwrapped
    rng = np.random.default_rng(0)
    fastest = 0.0
    for seed in range(4):  # RandomPath's first two tasks are gentler
        if seed >= 2 and fastest > 0.99:
            break
        env.reset(seed=seed)
        sign = rng.choice([-1.0, 1.0], 7)
        for _ in range(150):
            sign = -sign
            *_, terminated, truncated, _ = env.step(sign.astype(np.float32))
            q, qdot = robot.data.qpos, robot.data.qvel
            assert np.all(np.abs(qdot) <= robot.velocity_limits)
            assert np.all(q >= robot.lower_limits) and np.all(q <= robot.upper_limits)
            fastest = max(fastest, float((np.abs(qdot) / robot.velocity_limits).max()))
            if terminated or truncated:
                break
    assert fastest > 0.99  # the attack does drive a joint to its speed limit


def test_dynamic_plant_stops_a_joint_at_its_end_stop():
    model = with_contact_count(lwr4_mjcf())
    data = mujoco.MjData(model)
    limits = np.radians([110, 110, 128, 128, 204, 184, 184])
    plant = DynamicPlant(model, data, limits)
    q = np.zeros(7)
    q[6] = model.jnt_range[6, 1] - 1e-3  # a7 just inside its upper limit
    plant.reset(q)
    push = np.zeros(7)
    push[6] = limits[6]
    for _ in range(20):  # the command runs past the stop; the joint must not
        plant.apply(push, 0.002)
        assert data.qpos[6] <= model.jnt_range[6, 1]
        assert abs(data.qvel[6]) <= limits[6]
    assert data.qpos[6] == pytest.approx(model.jnt_range[6, 1])


@pytest.mark.parametrize("plant", ["kinematic", "dynamic"])
def test_snapshot_and_restore_give_the_same_future(plant):
    env = gym.make("bfr_gym/RandomLine-v3", plant=plant).unwrapped
    env.reset(seed=4)
    actions = np.random.default_rng(1).uniform(-1, 1, size=(4, 7)).astype(np.float32)
    env.step(actions[0])
    snapshot = env.snapshot()
    first = [env.step(a) for a in actions[1:]]
    env.restore(snapshot)
    second = [env.step(a) for a in actions[1:]]
    for (obs_a, reward_a, *_), (obs_b, reward_b, *_) in zip(first, second, strict=True):
        np.testing.assert_array_equal(obs_a, obs_b)
        assert reward_a == reward_b


def test_restore_refuses_a_snapshot_of_another_episode():
    env = gym.make("bfr_gym/RandomLine-v3").unwrapped
    env.reset(seed=4)
    snapshot = env.snapshot()
    env.reset(seed=5)
    with pytest.raises(bfr_gym.InputError, match="snapshot of the current episode"):
        env.restore(snapshot)


@pytest.mark.parametrize("env_id", ["bfr_gym/LineTracking-v2", "bfr_gym/RandomLine-v3"])
def test_the_stepwise_kinematic_loop_equals_the_compiled_one(env_id):
    envs = [gym.make(env_id, controller_implementation=name) for name in ("auto", "reference")]
    assert envs[0].unwrapped.controller is None
    rng = np.random.default_rng(4)
    observations = [env.reset(seed=7)[0] for env in envs]
    for _ in range(40):
        action = rng.uniform(-1, 1, 7).astype(np.float32)
        results = [env.step(action) for env in envs]
        (obs_a, reward_a, term_a, trunc_a, info_a), (obs_b, reward_b, term_b, trunc_b, info_b) = results
        np.testing.assert_allclose(obs_a, obs_b, atol=1e-6)
        assert reward_a == pytest.approx(reward_b, abs=1e-9)
        assert (term_a, trunc_a) == (term_b, trunc_b)
        np.testing.assert_allclose(info_a["deviation"], info_b["deviation"], atol=1e-9)
        if term_a or trunc_a:
            break
    del observations


def test_the_servo_tracks_a_smooth_command_to_micro_radians():
    """With the inverse dynamics fed forward, the measured joints follow the reference; with velocity
    feed-forward and gravity compensation alone they lagged it by 0.4-0.6 mrad at these speeds."""
    model = with_contact_count(lwr4_mjcf())
    data = mujoco.MjData(model)
    plant = DynamicPlant(model, data, np.radians([110, 110, 128, 128, 204, 184, 184]))
    plant.reset(np.array([0.0, 0.5, 0.0, -1.0, 0.0, 0.5, 0.0]))
    velocity = np.array([0.4, 0.2, -0.3, 0.2, 0.3, 0.1, 0.2])
    for k in range(300):
        plant.apply(velocity * min(1.0, k / 100) * np.cos(k / 150), 0.002)  # ramp up, then slowly varying
    assert np.abs(data.qpos - plant.command_configuration()).max() < 1e-5


def test_measured_feedback_runs_the_controller_on_the_simulated_joints():
    env = gym.make("bfr_gym/LineTracking-v2", plant="dynamic", feedback="measured").unwrapped
    env.reset(seed=0)
    env.step(np.full(7, 0.3, dtype=np.float32))
    np.testing.assert_array_equal(env.plant.command_configuration(), env.data.qpos)
    assert not np.array_equal(env.plant._q_cmd, env.data.qpos)  # the servo's reference is its own


def test_model_uncertainty_is_drawn_per_episode_from_the_seed_and_leaves_the_task():
    kwargs: dict[str, Any] = {"plant": "dynamic", "mass_scale": (0.7, 1.3), "servo_gain_scale": (0.8, 1.2)}
    envs = [gym.make("bfr_gym/RandomLine-v3", **kwargs).unwrapped for _ in range(2)]
    nominal = gym.make("bfr_gym/RandomLine-v3", plant="dynamic").unwrapped
    links = np.unique(nominal.model.jnt_bodyid)
    for seed in (3, 4, 3):
        for env in envs:
            env.reset(seed=seed)
        nominal.reset(seed=seed)
        np.testing.assert_array_equal(envs[0].model_scales[0], envs[1].model_scales[0])
        np.testing.assert_array_equal(envs[0].task.q0, nominal.task.q0)  # drawn after the task
        mass, gains = envs[0].model_scales
        np.testing.assert_allclose(envs[0].model.body_mass[links], nominal.model.body_mass[links] * mass)
        np.testing.assert_allclose(envs[0].model.actuator_gainprm[:, 0], nominal.model.actuator_gainprm[:, 0] * gains)
        steps = [env.step(np.full(7, 0.5, dtype=np.float32))[0] for env in envs]
        np.testing.assert_array_equal(steps[0], steps[1])
    assert nominal.model_scales is None


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"feedback": "measured"}, "act on the dynamic plant only"),
        ({"mass_scale": (0.9, 1.1)}, "act on the dynamic plant only"),
        ({"plant": "dynamic", "feedback": "encoders"}, "unknown feedback 'encoders'; accepted are"),
        ({"plant": "dynamic", "servo_gain_scale": (2.0, 1.0)}, "servo_gain_scale must be None"),
    ],
)
def test_bad_dynamic_plant_kwargs_fail_at_make(kwargs, message):
    with pytest.raises(bfr_gym.ConfigurationError, match=message):
        gym.make("bfr_gym/RandomLine-v3", **kwargs)
