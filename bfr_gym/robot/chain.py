"""The robot's kinematic chain, compiled: forward kinematics and the TCP Jacobian from a parameter table.

The same chain pinocchio builds from the generated MJCF (tested to 1e-12 against it), in scalar loops: at
this size, temporaries and views cost as much as the arithmetic.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.jit import jit
from bfr_gym.robot.arm_model import JointChain

if TYPE_CHECKING:
    from bfr_gym.robot.kinematics import Kinematics

FloatArray = NDArray[np.float64]

#: Layout of a forward-kinematics result (:func:`chain_into`'s ``out``): TCP position (3), rotation row-major
#: (9), joint positions (7 x 3), joint axes (7 x 3), world frame.
FK_P, FK_R, FK_JP, FK_JA, FK_SIZE = 0, 3, 12, 33, 54
#: Columns of a chain row (:func:`compiled_chain`): translation, rotation row-major, joint axis.
ROW_T, ROW_R, ROW_AXIS, ROW_SIZE = 0, 3, 12, 15


class CompiledRobot(NamedTuple):
    """The robot as the compiled kernels read it.

    Attributes:
        chain: :func:`compiled_chain` of the robot at its frame, shape (8, 15).
        velocity_limits: [rad/s], shape (7,).
        lower_limits, upper_limits: Position limits [rad], shape (7,).
    """

    chain: FloatArray
    velocity_limits: FloatArray
    lower_limits: FloatArray
    upper_limits: FloatArray


def compiled_chain(chain: JointChain) -> FloatArray:
    """The chain ``F_0 R_0(q_0) F_1 ... R_6(q_6) F_7`` as rows (8, 15): row ``i`` holds ``F_i``'s translation
    [m] (3) and rotation, row-major (9), then joint ``i``'s unit axis in its frame (3; zero in the last row)."""
    n = chain.axes.shape[0]
    rows = np.zeros((n + 1, ROW_SIZE))
    rows[:, ROW_T:ROW_R] = chain.fixed[:, :3, 3]
    rows[:, ROW_R:ROW_AXIS] = chain.fixed[:, :3, :3].reshape(n + 1, 9)
    rows[:n, ROW_AXIS:] = chain.axes
    return rows


def compiled_robot(kinematics: Kinematics) -> CompiledRobot:
    """:class:`CompiledRobot` of ``kinematics``' robot at its frame (TCP or flange)."""
    lower, upper = kinematics.position_limits()
    return CompiledRobot(compiled_chain(kinematics.chain), kinematics.velocity_limits(), lower, upper)


@jit
def chain_into(q: FloatArray, chain: FloatArray, out: FloatArray) -> None:
    """Walk the chain (8, 15) in scalars into the flat ``out`` (FK_SIZE,): no temporaries and no views, which
    at this size cost as much as the arithmetic."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    px, py, pz = 0.0, 0.0, 0.0
    for i in range(8):
        ox, oy, oz = chain[i, 0], chain[i, 1], chain[i, 2]
        px += r00 * ox + r01 * oy + r02 * oz
        py += r10 * ox + r11 * oy + r12 * oz
        pz += r20 * ox + r21 * oy + r22 * oz
        f00, f01, f02, f10, f11, f12, f20, f21, f22 = (
            chain[i, 3],
            chain[i, 4],
            chain[i, 5],
            chain[i, 6],
            chain[i, 7],
            chain[i, 8],
            chain[i, 9],
            chain[i, 10],
            chain[i, 11],
        )
        # R <- R F_i (exact for an identity F_i, as the LWR4+'s are)
        r00, r01, r02 = (
            r00 * f00 + r01 * f10 + r02 * f20,
            r00 * f01 + r01 * f11 + r02 * f21,
            r00 * f02 + r01 * f12 + r02 * f22,
        )
        r10, r11, r12 = (
            r10 * f00 + r11 * f10 + r12 * f20,
            r10 * f01 + r11 * f11 + r12 * f21,
            r10 * f02 + r11 * f12 + r12 * f22,
        )
        r20, r21, r22 = (
            r20 * f00 + r21 * f10 + r22 * f20,
            r20 * f01 + r21 * f11 + r22 * f21,
            r20 * f02 + r21 * f12 + r22 * f22,
        )
        if i == 7:
            break
        x, y, z = chain[i, 12], chain[i, 13], chain[i, 14]
        out[FK_JP + 3 * i], out[FK_JP + 3 * i + 1], out[FK_JP + 3 * i + 2] = px, py, pz
        out[FK_JA + 3 * i] = r00 * x + r01 * y + r02 * z
        out[FK_JA + 3 * i + 1] = r10 * x + r11 * y + r12 * z
        out[FK_JA + 3 * i + 2] = r20 * x + r21 * y + r22 * z
        c, sn = np.cos(q[i]), np.sin(q[i])
        k = 1.0 - c
        a00, a01, a02 = c + x * x * k, x * y * k - z * sn, x * z * k + y * sn
        a10, a11, a12 = y * x * k + z * sn, c + y * y * k, y * z * k - x * sn
        a20, a21, a22 = z * x * k - y * sn, z * y * k + x * sn, c + z * z * k
        r00, r01, r02 = (
            r00 * a00 + r01 * a10 + r02 * a20,
            r00 * a01 + r01 * a11 + r02 * a21,
            r00 * a02 + r01 * a12 + r02 * a22,
        )
        r10, r11, r12 = (
            r10 * a00 + r11 * a10 + r12 * a20,
            r10 * a01 + r11 * a11 + r12 * a21,
            r10 * a02 + r11 * a12 + r12 * a22,
        )
        r20, r21, r22 = (
            r20 * a00 + r21 * a10 + r22 * a20,
            r20 * a01 + r21 * a11 + r22 * a21,
            r20 * a02 + r21 * a12 + r22 * a22,
        )
    out[FK_P], out[FK_P + 1], out[FK_P + 2] = px, py, pz
    out[FK_R], out[FK_R + 1], out[FK_R + 2] = r00, r01, r02
    out[FK_R + 3], out[FK_R + 4], out[FK_R + 5] = r10, r11, r12
    out[FK_R + 6], out[FK_R + 7], out[FK_R + 8] = r20, r21, r22


@jit
def forward_kinematics(q: FloatArray, chain: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """TCP pose and joint frames: ``(p (3,), R (3, 3), joint_positions (7, 3), joint_axes_world (7, 3))``."""
    out = np.empty(FK_SIZE)
    chain_into(q, chain, out)
    return (
        out[FK_P : FK_P + 3].copy(),
        out[FK_R : FK_R + 9].copy().reshape((3, 3)),
        out[FK_JP : FK_JP + 21].copy().reshape((7, 3)),
        out[FK_JA : FK_JA + 21].copy().reshape((7, 3)),
    )


@jit
def tcp_jacobian(p: FloatArray, joint_positions: FloatArray, joint_axes: FloatArray) -> FloatArray:
    """Geometric Jacobian at the TCP, world axes (LOCAL_WORLD_ALIGNED), (6, 7)."""
    jac = np.empty((6, joint_positions.shape[0]))
    tcp_jacobian_into(p, joint_positions, joint_axes, jac)
    return jac


@jit
def tcp_jacobian_into(p: FloatArray, joint_positions: FloatArray, joint_axes: FloatArray, jac: FloatArray) -> None:
    for i in range(joint_positions.shape[0]):
        w = joint_axes[i]
        r = p - joint_positions[i]
        jac[0, i] = w[1] * r[2] - w[2] * r[1]
        jac[1, i] = w[2] * r[0] - w[0] * r[2]
        jac[2, i] = w[0] * r[1] - w[1] * r[0]
        jac[3, i] = w[0]
        jac[4, i] = w[1]
        jac[5, i] = w[2]
