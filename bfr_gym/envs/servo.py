"""The dynamic plant's joint servo: the inverse-dynamics feed-forward of the commanded motion, the drives' limits,
and the per-episode model uncertainty for sim-to-real studies.

A position-controlled arm's joint controller (KUKA's, Franka's; MuJoCo Playground's and robosuite's controllers)
adds the torque that the model's inverse dynamics gives for the commanded motion to its PD feedback, so the
feedback only corrects what the model gets wrong. Here that torque comes from MuJoCo's ``mj_inverse`` on the
*nominal* model (the robot's file, constraints off): with :class:`ModelUncertainty` the simulated links and servo
gains differ from it, as a real arm differs from its data sheet, and the feedback has to make up for it.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final

import mujoco
import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.jit import jit
from bfr_gym.envs.mujoco_calls import c_functions
from bfr_gym.errors import ConfigurationError

FloatArray = NDArray[np.float64]

#: Widest accepted scale range: a factor outside it is no longer "uncertainty" about a data sheet.
SCALE_RANGE: Final = (0.1, 10.0)


class InverseDynamics:
    """The nominal model's inverse dynamics ``tau = M(q) q̈ + c(q, q̇) + g(q) - tau_passive(q, q̇)``.

    Args:
        model: The robot's MuJoCo model (copied, so later changes to ``model`` do not reach it); its gravity
            compensation (``gravcomp``) is ignored, so ``tau`` carries gravity, and its constraints (joint
            limits, contacts) are off: the feed-forward is that of the free motion.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = copy.copy(model)
        self.model.body_gravcomp[:] = 0.0
        self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
        self.data = mujoco.MjData(self.model)

    def torque(self, q: FloatArray, qdot: FloatArray, qddot: FloatArray) -> FloatArray:
        """Joint torques [N m] (nv,) for the motion ``(q, q̇, q̈)`` [rad, rad/s, rad/s²], (nv,) each: what the
        dynamic plant's compiled period feeds forward (:func:`inverse_dynamics_into`)."""
        data = self.data
        motion = (np.ascontiguousarray(value, dtype=float) for value in (q, qdot, qddot))
        inverse_dynamics_into(
            c_functions()[2], self.model._address, data._address, data.qpos, data.qvel, data.qacc, *motion
        )
        torque: FloatArray = data.qfrc_inverse.copy()
        return torque


@jit
def inverse_dynamics_into(
    inverse: Any, model: int, data: int, qpos: FloatArray, qvel: FloatArray, qacc: FloatArray, q: FloatArray,
    qdot: FloatArray, qddot: FloatArray,
) -> None:
    """MuJoCo's ``mj_inverse`` (``inverse``, :func:`bfr_gym.envs.mujoco_calls.c_functions`) of the motion ``(q, q̇,
    q̈)`` [rad, rad/s, rad/s²] (nv,) on the inverse dynamics' ``mjModel*``/``mjData*`` addresses, whose ``qpos``,
    ``qvel``, ``qacc`` views it writes first; the torque [N m] is then that data's ``qfrc_inverse``."""
    for i in range(q.shape[0]):
        qpos[i], qvel[i], qacc[i] = q[i], qdot[i], qddot[i]
    inverse(model, data)


@jit
def enforce_joint_limits(
    qpos: FloatArray, qvel: FloatArray, before: FloatArray, h: float, speed: FloatArray, lower: FloatArray,
    upper: FloatArray,
) -> None:
    """The drives' speed limits and the joints' end stops as hard constraints on a physics step of ``h`` [s] that
    started at ``before`` [rad] (nq,), in place on ``qpos`` [rad] and ``qvel`` [rad/s]: a clamped speed also
    shortens the step's motion (MuJoCo's integrator took ``qpos = before + h qvel`` with the unclamped speed),
    and a joint past a stop is put on it without outward speed."""
    n = qpos.shape[0]
    too_fast = False
    for i in range(n):
        too_fast |= abs(qvel[i]) > speed[i]
    if too_fast:
        for i in range(n):
            qvel[i] = min(max(qvel[i], -speed[i]), speed[i])
            qpos[i] = before[i] + h * qvel[i]
    for i in range(n):
        if qpos[i] < lower[i]:
            qpos[i] = lower[i]
            qvel[i] = max(qvel[i], 0.0)
        elif qpos[i] > upper[i]:
            qpos[i] = upper[i]
            qvel[i] = min(qvel[i], 0.0)


def _scale_range(name: str, value: object) -> tuple[float, float] | None:
    if value is None:
        return None
    low, high = SCALE_RANGE
    if (
        not isinstance(value, Sequence)
        or isinstance(value, str)
        or len(value) != 2
        or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value)
        or not low <= value[0] <= value[1] <= high
    ):
        raise ConfigurationError(
            f"{name} must be None (off) or a range (low, high) of factors with {low} <= low <= high <= {high}, "
            f"got {value!r}"
        )
    return float(value[0]), float(value[1])


@dataclass(frozen=True)
class ModelUncertainty:
    """Per-episode scale factors of the simulated arm against its nominal model, drawn uniformly.

    Attributes:
        mass_scale: ``(low, high)``: each link's mass and rotational inertia scaled by its own factor (so its
            radius of gyration stays); None keeps them.
        servo_gain_scale: ``(low, high)``: each joint's servo stiffness ``kp`` and damping ``kv`` scaled by its own
            factor; None keeps them.
    """

    mass_scale: tuple[float, float] | None = None
    servo_gain_scale: tuple[float, float] | None = None

    @classmethod
    def of(cls, mass_scale: object, servo_gain_scale: object) -> ModelUncertainty:
        """Checked kwargs; raises :class:`ConfigurationError` naming what is accepted."""
        return cls(_scale_range("mass_scale", mass_scale), _scale_range("servo_gain_scale", servo_gain_scale))

    @property
    def enabled(self) -> bool:
        return self.mass_scale is not None or self.servo_gain_scale is not None

    def draw(self, rng: np.random.Generator, links: int, joints: int) -> tuple[FloatArray, FloatArray]:
        """Factors ``(mass (links,), servo gains (joints,))``; 1 where off. Draws from ``rng`` only what is on,
        masses first, so switching one on does not change the other's draws."""
        mass, gains = np.ones(links), np.ones(joints)
        if self.mass_scale is not None:
            mass = rng.uniform(*self.mass_scale, size=links)
        if self.servo_gain_scale is not None:
            gains = rng.uniform(*self.servo_gain_scale, size=joints)
        return mass, gains
