"""Plants that execute the controller's joint velocity command ``qdot_c`` on the MuJoCo model.

* :class:`KinematicPlant` (the paper's assumption): the joints follow ``qdot_c`` exactly,
  ``q <- q + dt qdot_c``; MuJoCo only evaluates kinematics and contacts.
* :class:`DynamicPlant`: MuJoCo rigid-body dynamics. The commanded configuration
  ``q_cmd <- q_cmd + dt qdot_c`` is tracked by the model's position servos with velocity feed-forward
  (``ctrl = q_cmd + (kv / kp) qdot_c`` gives ``tau = kp (q_cmd - q) + kv (qdot_c - qdot)``), limited to
  the effort limits, with gravity compensated on every link (``gravcomp``). The controller runs on
  ``q_cmd``, as on a position-controlled arm, so its guarantee holds for the commanded pose; the
  measured pose deviates from it by the servo's tracking error.
"""

from __future__ import annotations

from typing import Literal, Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.mjcf import SERVO_KP, SERVO_KV

FloatArray = NDArray[np.float64]
PlantName = Literal["kinematic", "dynamic"]
PLANT_NAMES: tuple[PlantName, ...] = ("kinematic", "dynamic")


class Plant(Protocol):
    """Owns the simulated joint state inside ``data``."""

    data: mujoco.MjData

    def reset(self, q: FloatArray) -> None:
        """Place the robot at rest at ``q`` [rad], (7,)."""
        ...

    def command_configuration(self) -> FloatArray:
        """Configuration the controller works on [rad], (7,)."""
        ...

    def apply(self, joint_velocity: FloatArray, dt: float) -> None:
        """Execute ``qdot_c`` [rad/s] (7,) for ``dt`` [s]; ``data`` then holds the new state with
        kinematics and contacts evaluated."""
        ...


class KinematicPlant:
    """Joints follow the command exactly (Euler step of the control period)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.model, self.data = model, data

    def reset(self, q: FloatArray) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = q
        mujoco.mj_forward(self.model, self.data)

    def command_configuration(self) -> FloatArray:
        return np.array(self.data.qpos)

    def apply(self, joint_velocity: FloatArray, dt: float) -> None:
        self.data.qpos[:] += dt * joint_velocity
        self.data.qvel[:] = joint_velocity
        self.data.time += dt
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)


class DynamicPlant:
    """MuJoCo dynamics with position servos tracking the integrated command."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.model, self.data = model, data
        self._feedforward = np.array(SERVO_KV) / np.array(SERVO_KP)
        self._q_cmd = np.zeros(model.nq)

    def reset(self, q: FloatArray) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = q
        self.data.ctrl[:] = q
        self._q_cmd = q.copy()
        mujoco.mj_forward(self.model, self.data)

    def command_configuration(self) -> FloatArray:
        return self._q_cmd.copy()

    def apply(self, joint_velocity: FloatArray, dt: float) -> None:
        substeps = round(dt / self.model.opt.timestep)
        if substeps < 1 or abs(substeps * self.model.opt.timestep - dt) > 1e-12:
            raise ConfigurationError(
                f"control period {dt} s must be a multiple of the simulation step {self.model.opt.timestep} s"
            )
        self._q_cmd = self._q_cmd + dt * joint_velocity
        self.data.ctrl[:] = self._q_cmd + self._feedforward * joint_velocity
        mujoco.mj_step(self.model, self.data, nstep=substeps)
        mujoco.mj_forward(self.model, self.data)  # contacts and site poses at the new state


def make_plant(name: str, model: mujoco.MjModel, data: mujoco.MjData) -> Plant:
    """The plant called ``name`` (``"kinematic"`` or ``"dynamic"``)."""
    if name == "kinematic":
        return KinematicPlant(model, data)
    if name == "dynamic":
        return DynamicPlant(model, data)
    raise ConfigurationError(f"unknown plant {name!r}; accepted are {PLANT_NAMES}")
