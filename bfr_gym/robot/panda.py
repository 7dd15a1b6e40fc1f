"""Franka Emika Panda: its modified-DH table and limits, the single source of its MJCF model.

Kinematics and limits are Franka's published values (modified DH: a = 0, 0, 0, 0.0825, -0.0825, 0, 0.088 m,
d = 0.333, 0, 0.316, 0, 0.384, 0, 0 m, alpha = 0, -pi/2, pi/2, pi/2, -pi/2, pi/2, pi/2; flange 0.107 m;
limits q1, q3, q5, q7 +-2.8973, q2 +-1.7628, q4 [-3.0718, -0.0698], q6 [-0.0175, 3.7525] rad; speeds 2.175
(q1-q4) and 2.61 (q5-q7) rad/s; torques 87 (q1-q4) and 12 (q5-q7) N m). Masses are **approximate**.
Joint 4 never reaches 0 and joint 6 barely goes below it: the Panda's limits are not symmetric.
"""

from __future__ import annotations

import math
from typing import Final

from bfr_gym.robot.dh import DHArm, DHJoint

_HALF_PI = math.pi / 2.0
_A: Final = (0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088)
_D: Final = (0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0)
_ALPHA: Final = (0.0, -_HALF_PI, _HALF_PI, _HALF_PI, -_HALF_PI, _HALF_PI, _HALF_PI)
_LOWER: Final = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
_UPPER: Final = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)
_SPEEDS: Final = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
_TORQUES: Final = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
_MASSES: Final = (4.97, 0.65, 3.23, 3.59, 1.23, 1.67, 0.74)

PANDA: Final = DHArm(
    name="franka_panda",
    convention="modified",
    joints=tuple(
        DHJoint(*row)
        for row in zip(_A, _D, _ALPHA, _LOWER, _UPPER, _SPEEDS, _TORQUES, _MASSES, strict=True)
    ),
    joint_names=tuple(f"joint{i}" for i in range(1, 8)),
    flange_offset=0.107,
    base_height=0.0,
    link_radius=(0.06, 0.06, 0.06, 0.055, 0.055, 0.05, 0.04),
    servo_kp=(1500.0, 1500.0, 1500.0, 1500.0, 200.0, 200.0, 100.0),
    servo_kv=(80.0, 80.0, 80.0, 80.0, 8.0, 8.0, 4.0),
    armature=(0.1, 0.1, 0.1, 0.1, 0.02, 0.02, 0.02),
)
