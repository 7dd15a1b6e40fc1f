"""The robot's kinematic chain, compiled: forward kinematics and the TCP Jacobian from a parameter table.

The same chain pinocchio builds from the generated MJCF (tested to 1e-12 against it), in scalar loops: at
this size, temporaries and views cost as much as the arithmetic.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.jit import jit
from bfr_gym.robot.kinematics import Kinematics
from bfr_gym.robot.lwr4 import FLANGE_OFFSET, LWR4_JOINTS

FloatArray = NDArray[np.float64]

#: Layout of a forward-kinematics result (:func:`chain_into`'s ``out``): TCP position (3), rotation row-major
#: (9), joint positions (7 x 3), joint axes (7 x 3), world frame.
FK_P, FK_R, FK_JP, FK_JA, FK_SIZE = 0, 3, 12, 33, 54


class CompiledRobot(NamedTuple):
    """The robot as the compiled kernels read it.

    Attributes:
        chain: Rows 0-6 joint offsets in the previous body [m], 7-13 joint axes, 14 the frame's offset along
            the last body's z [m] (flange offset + tool length for the TCP), shape (15, 3).
        velocity_limits: [rad/s], shape (7,).
        lower_limits, upper_limits: Position limits [rad], shape (7,).
    """

    chain: FloatArray
    velocity_limits: FloatArray
    lower_limits: FloatArray
    upper_limits: FloatArray


def lwr4_chain(frame_offset: float) -> FloatArray:
    """The LWR4+ chain (15, 3) (see :class:`CompiledRobot`) with the frame ``frame_offset`` [m] past a7."""
    rows = [j.offset for j in LWR4_JOINTS] + [j.axis for j in LWR4_JOINTS] + [(0.0, 0.0, frame_offset)]
    return np.array(rows, dtype=np.float64)


def compiled_robot(kinematics: Kinematics) -> CompiledRobot:
    """:class:`CompiledRobot` of ``kinematics``' robot at its frame (flange or TCP)."""
    offset = FLANGE_OFFSET + (kinematics.tool_length if kinematics.frame == "tcp" else 0.0)
    lower, upper = kinematics.position_limits()
    return CompiledRobot(lwr4_chain(offset), kinematics.velocity_limits(), lower, upper)


@jit
def chain_into(q: FloatArray, chain: FloatArray, out: FloatArray) -> None:
    """Walk the chain (15, 3) in scalars into the flat ``out`` (FK_SIZE,): no temporaries and no views, which
    at this size cost as much as the arithmetic."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    px, py, pz = 0.0, 0.0, 0.0
    for i in range(7):
        ox, oy, oz = chain[i, 0], chain[i, 1], chain[i, 2]
        px += r00 * ox + r01 * oy + r02 * oz
        py += r10 * ox + r11 * oy + r12 * oz
        pz += r20 * ox + r21 * oy + r22 * oz
        x, y, z = chain[7 + i, 0], chain[7 + i, 1], chain[7 + i, 2]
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
    out[FK_R], out[FK_R + 1], out[FK_R + 2] = r00, r01, r02
    out[FK_R + 3], out[FK_R + 4], out[FK_R + 5] = r10, r11, r12
    out[FK_R + 6], out[FK_R + 7], out[FK_R + 8] = r20, r21, r22
    tx, ty, tz = chain[14, 0], chain[14, 1], chain[14, 2]
    out[FK_P] = px + r00 * tx + r01 * ty + r02 * tz
    out[FK_P + 1] = py + r10 * tx + r11 * ty + r12 * tz
    out[FK_P + 2] = pz + r20 * tx + r21 * ty + r22 * tz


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
