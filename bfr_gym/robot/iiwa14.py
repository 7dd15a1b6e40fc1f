"""KUKA LBR iiwa 14 R820: its DH table and limits, the single source of its MJCF model.

Kinematics and limits are KUKA's published values (d1 = 0.36, d3 = 0.42, d5 = 0.40 m, flange d7 = 0.126 m;
limits +-170, +-120, +-170, +-120, +-170, +-120, +-175 deg; speeds 85, 85, 100, 75, 130, 135, 135 deg/s;
torques 320, 320, 176, 176, 110, 40, 40 N m). The joint structure is the LWR4+'s, with its twist signs, so
that positive joint angles turn the same way on both arms. Link masses are those of public models (26.3 kg
in all); their distribution (a solid cylinder per link) is **approximate**.
"""

from __future__ import annotations

import math
from typing import Final

from bfr_gym.robot.dh import DHArm, DHJoint

_DEG = math.pi / 180.0
_HALF_PI = math.pi / 2.0
_D: Final = (0.36, 0.0, 0.42, 0.0, 0.40, 0.0, 0.126)
_ALPHA: Final = (_HALF_PI, -_HALF_PI, -_HALF_PI, _HALF_PI, _HALF_PI, -_HALF_PI, 0.0)
_LIMITS_DEG: Final = (170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0)
_SPEEDS_DEG: Final = (85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0)
_TORQUES: Final = (320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0)
_MASSES: Final = (6.404, 7.89, 2.54, 4.82, 1.76, 2.5, 0.42)

IIWA14: Final = DHArm(
    name="kuka_iiwa14",
    convention="standard",
    joints=tuple(
        DHJoint(0.0, d, alpha, -limit * _DEG, limit * _DEG, speed * _DEG, torque, mass)
        for d, alpha, limit, speed, torque, mass in zip(
            _D, _ALPHA, _LIMITS_DEG, _SPEEDS_DEG, _TORQUES, _MASSES, strict=True
        )
    ),
    joint_names=tuple(f"a{i}" for i in range(1, 8)),
    flange_offset=0.0,
    base_height=0.0,
    link_radius=(0.075, 0.075, 0.07, 0.07, 0.065, 0.06, 0.045),
    servo_kp=(4000.0, 4000.0, 2000.0, 2000.0, 800.0, 300.0, 150.0),
    servo_kv=(200.0, 200.0, 80.0, 80.0, 25.0, 10.0, 4.0),
    armature=(0.25, 0.25, 0.12, 0.12, 0.05, 0.02, 0.02),
)
