"""The KUKA LWR4+: parameter table, generated MJCF model and pinocchio kinematics."""

from bfr_gym.robot.kinematics import FRAME_NAMES, Kinematics, build_pinocchio_model
from bfr_gym.robot.lwr4 import DEFAULT_TOOL_LENGTH, LWR4_JOINTS, N_JOINTS, JointSpec
from bfr_gym.robot.mjcf import ASSET_PATH, lwr4_mjcf

__all__ = [
    "ASSET_PATH",
    "DEFAULT_TOOL_LENGTH",
    "FRAME_NAMES",
    "LWR4_JOINTS",
    "N_JOINTS",
    "JointSpec",
    "Kinematics",
    "build_pinocchio_model",
    "lwr4_mjcf",
]
