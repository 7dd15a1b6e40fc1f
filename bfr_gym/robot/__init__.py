"""Robots: each is one MJCF file (a chain of hinges to a ``tcp`` site) that MuJoCo, pinocchio and
:class:`ArmModel` read. Shipped: the KUKA LWR4+ (the default), KUKA LBR iiwa 14 and Franka Panda."""

from bfr_gym.robot.arm_model import ArmModel, JointChain
from bfr_gym.robot.catalog import ROBOT_NAMES, robot_mjcf
from bfr_gym.robot.kinematics import FRAME_NAMES, Kinematics, build_pinocchio_model
from bfr_gym.robot.lwr4 import DEFAULT_TOOL_LENGTH, LWR4_JOINTS, N_JOINTS, JointSpec
from bfr_gym.robot.mjcf import ASSET_PATH, lwr4_mjcf

__all__ = [
    "ASSET_PATH",
    "DEFAULT_TOOL_LENGTH",
    "FRAME_NAMES",
    "LWR4_JOINTS",
    "N_JOINTS",
    "ROBOT_NAMES",
    "ArmModel",
    "JointChain",
    "JointSpec",
    "Kinematics",
    "build_pinocchio_model",
    "lwr4_mjcf",
    "robot_mjcf",
]
