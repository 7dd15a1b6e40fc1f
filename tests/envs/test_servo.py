"""The dynamic plant's servo: the inverse dynamics it feeds forward and the model uncertainty's draws."""

import mujoco
import numpy as np
import pytest

from bfr_gym.envs.servo import InverseDynamics, ModelUncertainty
from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.mjcf import lwr4_mjcf


def test_the_feed_forward_torque_produces_the_commanded_acceleration():
    """Applied to the model without servos or gravity compensation, the torque gives back q̈ (forward dynamics)."""
    model = mujoco.MjModel.from_xml_string(lwr4_mjcf())
    inverse = InverseDynamics(model)
    rng = np.random.default_rng(3)
    free = inverse.model  # the same model the torque comes from: no gravcomp, constraints off
    data = mujoco.MjData(free)
    for _ in range(5):
        q, qdot, qddot = rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7), rng.uniform(-5, 5, 7)
        torque = inverse.torque(q, qdot, qddot)
        data.qpos[:], data.qvel[:], data.ctrl[:] = q, qdot, 0.0
        data.qfrc_applied[:] = torque
        free.actuator_gainprm[:, 0] = 0.0  # servos off: only the applied torque acts
        free.actuator_biasprm[:] = 0.0
        mujoco.mj_forward(free, data)
        np.testing.assert_allclose(data.qacc, qddot, atol=1e-8)
    assert model.body_gravcomp.max() == 1.0  # the caller's model is left as it was


def test_gravity_is_in_the_feed_forward():
    model = mujoco.MjModel.from_xml_string(lwr4_mjcf())
    at_rest = InverseDynamics(model).torque(np.array([0, 1.0, 0, 0, 0, 0, 0]), np.zeros(7), np.zeros(7))
    assert abs(at_rest[1]) > 10.0  # the shoulder holds the arm leaning forward


@pytest.mark.parametrize(
    "value", [(0.5,), (1.2, 0.8), (0.0, 1.0), (1.0, 11.0), ("a", 1.0), (True, 1.0), (float("nan"), 1.0), "0.5 2"]
)
def test_bad_scale_ranges_are_refused(value):
    with pytest.raises(ConfigurationError, match=r"mass_scale must be None \(off\) or a range"):
        ModelUncertainty.of(value, None)


def test_only_what_is_on_is_drawn():
    off = ModelUncertainty.of(None, None)
    rng = np.random.default_rng(0)
    mass, gains = off.draw(rng, 7, 7)
    assert not off.enabled and np.all(mass == 1.0) and np.all(gains == 1.0)
    assert rng.uniform() == np.random.default_rng(0).uniform()  # nothing drawn
    both = ModelUncertainty.of((0.8, 1.2), (0.5, 0.6))
    mass, gains = both.draw(np.random.default_rng(1), 7, 7)
    assert np.all((mass >= 0.8) & (mass <= 1.2)) and np.all((gains >= 0.5) & (gains <= 0.6))
    masses_only, _ = ModelUncertainty.of((0.8, 1.2), None).draw(np.random.default_rng(1), 7, 7)
    np.testing.assert_array_equal(masses_only, mass)  # masses first: the gains' switch does not change them
