"""One agent period of the dynamic plant in one compiled call: the controller's steps, the servo and MuJoCo's physics.

:class:`bfr_gym.envs.plant.DynamicPlant` runs this; its docstring says what the servo does. Per control period:
the compiled control step (:func:`bfr_gym.control.loop.command`) on the configuration the controller works on, the
nominal model's inverse dynamics of the commanded motion (``mj_inverse``), the physics steps with the servo's
reference moving within the period and the drives' limits enforced after each (``mj_step``,
:func:`bfr_gym.envs.servo.enforce_joint_limits`), then ``mj_forward`` at the new state, the cost check on the
simulated joints (:func:`bfr_gym.control.loop.outside`) and the contact count. MuJoCo's functions come from
:mod:`bfr_gym.envs.mujoco_calls`; the MuJoCo arrays are the plant's views of its ``MjData`` (and of the inverse
dynamics' ``MjData``), written in place. Compiled without Python's lock, so that the native vector env can step
its sub-envs on several threads.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from bfr_gym.control.inputs import KernelInputs
from bfr_gym.control.loop import command, outside
from bfr_gym.core.jit import jit, jit_nogil
from bfr_gym.envs.servo import enforce_joint_limits, inverse_dynamics_into

FloatArray = NDArray[np.float64]


class Drive(NamedTuple):
    """The arrays of one dynamic plant that the compiled period reads and writes.

    Attributes:
        qpos, qvel, ctrl, sensordata: Views of the plant's ``MjData`` [rad, rad/s, rad, -].
        inverse_qpos, inverse_qvel, inverse_qacc, qfrc_inverse: Views of the inverse dynamics' ``MjData``
            [rad, rad/s, rad/s², N m].
        q_cmd: The commanded configuration [rad] (nq,), advanced in place.
        qdot_prev: The previous command ``qdot_c`` [rad/s] (nq,), for the commanded acceleration; in place.
        kp: The servos' nominal stiffness [N m/rad] (nq,). velocity_gain: ``kv / kp`` [s] (nq,).
        speed, lower, upper: Velocity limits [rad/s] and position limits [rad] (nq,).
        before: Scratch (nq,): the joints at the start of a physics step.
    """

    qpos: FloatArray
    qvel: FloatArray
    ctrl: FloatArray
    sensordata: FloatArray
    inverse_qpos: FloatArray
    inverse_qvel: FloatArray
    inverse_qacc: FloatArray
    qfrc_inverse: FloatArray
    q_cmd: FloatArray
    qdot_prev: FloatArray
    kp: FloatArray
    velocity_gain: FloatArray
    speed: FloatArray
    lower: FloatArray
    upper: FloatArray
    before: FloatArray


class Physics(NamedTuple):
    """MuJoCo's functions (:mod:`bfr_gym.envs.mujoco_calls`) and the ``mjModel*``/``mjData*`` addresses they act on:
    the plant's model and data, and the nominal model and data of its inverse dynamics."""

    step: Any
    forward: Any
    inverse: Any
    model: int
    data: int
    inverse_model: int
    inverse_data: int


@jit
def control_period(
    physics: Physics, drive: Drive, qdot_c: FloatArray, dt: float, timestep: float, substeps: int
) -> None:
    """Execute ``qdot_c`` [rad/s] (nq,) for one control period ``dt`` = ``substeps`` physics steps of ``timestep``
    [s]: the servo's reference ``q_cmd + t qdot_c`` at the start of each physics step, plus the velocity and
    inverse-dynamics feed-forward of ``(q_cmd, qdot_c, (qdot_c - qdot_prev) / dt)`` as a reference offset; then
    ``q_cmd += dt qdot_c``, ``qdot_prev = qdot_c`` and ``mj_forward`` at the new state."""
    n = qdot_c.shape[0]
    start, qddot = drive.q_cmd.copy(), np.empty(n)
    for i in range(n):
        qddot[i] = (qdot_c[i] - drive.qdot_prev[i]) / dt
    inverse_dynamics_into(
        physics.inverse, physics.inverse_model, physics.inverse_data, drive.inverse_qpos, drive.inverse_qvel,
        drive.inverse_qacc, start, qdot_c, qddot,
    )  # fmt: skip
    # A position servo's torque is kp (ctrl - q) - kv qdot: this offset adds the velocity and torque terms.
    offset = np.empty(n)
    for i in range(n):
        offset[i] = drive.velocity_gain[i] * qdot_c[i] + drive.qfrc_inverse[i] / drive.kp[i]
    for s in range(substeps):
        elapsed = s * timestep
        for i in range(n):
            drive.ctrl[i] = start[i] + elapsed * qdot_c[i] + offset[i]
        drive.before[:] = drive.qpos
        physics.step(physics.model, physics.data)
        enforce_joint_limits(drive.qpos, drive.qvel, drive.before, timestep, drive.speed, drive.lower, drive.upper)
    for i in range(n):
        drive.q_cmd[i] = start[i] + dt * qdot_c[i]
        drive.qdot_prev[i] = qdot_c[i]
    physics.forward(physics.model, physics.data)  # contacts, sensors and site poses at the new state


@jit_nogil
def advance_dynamic(
    physics: Physics,
    drive: Drive,
    contact_index: int,
    timestep: float,
    substeps: int,
    measured_feedback: bool,
    first_step: int,
    qdot_n: FloatArray,
    steps: int,
    tolerance: float,
    inputs: KernelInputs,
) -> tuple[int, int, bool, bool, bool, float, bool]:
    """Up to ``steps`` control periods from control step ``first_step`` with ``qdot_n`` [rad/s] held, the controller
    on ``q_cmd`` (or on the simulated joints with ``measured_feedback``); stops before a step that would take a
    joint to its limit or leave a bound, and after a step that ends in contact (``sensordata[contact_index]``).

    Returns ``(steps done, 1-based joint at its limit or 0, the simulated pose left a bound or the tracking
    tolerance by more than tolerance, bound stop, contact, sum of self-motion scales, task velocity limited)``.
    """
    dt = inputs.gains.dt
    done, joint, exceeded, stop, contact, scale_sum, limited = 0, 0, False, False, False, 0.0, False
    for k in range(first_step, first_step + steps):
        q = drive.qpos.copy() if measured_feedback else drive.q_cmd.copy()
        qdot_c, scale, task_limited, joint, stop = command(q, k, qdot_n, tolerance, inputs)
        scale_sum += scale
        limited |= task_limited
        if joint != 0 or stop:
            break
        control_period(physics, drive, qdot_c, dt, timestep, substeps)
        done += 1
        exceeded |= outside(drive.qpos, k + 1, tolerance, inputs)
        if drive.sensordata[contact_index] > 0.0:
            contact = True
            break
    return done, joint, exceeded, stop, contact, scale_sum, limited
