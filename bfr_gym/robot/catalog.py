"""The robots shipped with bfr_gym, by name: each is one generated MJCF file (:mod:`bfr_gym.robot.arm_model`).

Add a robot by adding its generator here (a DH table for :func:`bfr_gym.robot.dh.arm_mjcf`, or any function
returning MJCF text with a ``tcp`` site), or use :meth:`bfr_gym.robot.arm_model.ArmModel.from_file` on
your own file.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import Final

from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.arm_model import ArmModel
from bfr_gym.robot.dh import arm_mjcf
from bfr_gym.robot.iiwa14 import IIWA14
from bfr_gym.robot.lwr4 import DEFAULT_TOOL_LENGTH
from bfr_gym.robot.mjcf import lwr4_mjcf
from bfr_gym.robot.panda import PANDA

#: Generators of each robot's MJCF text from the tool length [m]; the first is the default robot.
GENERATORS: Final[dict[str, Callable[[float], str]]] = {
    "lwr4plus": lwr4_mjcf,
    "iiwa14": lambda tool_length: arm_mjcf(IIWA14, tool_length),
    "panda": lambda tool_length: arm_mjcf(PANDA, tool_length),
}
ROBOT_NAMES: Final = tuple(GENERATORS)
#: Folder of the shipped models (default tool), for viewing: ``python -m mujoco.viewer --mjcf=<file>``.
ASSETS: Final = Path(__file__).resolve().parent.parent / "assets"


def robot_mjcf(name: str, tool_length: float = DEFAULT_TOOL_LENGTH) -> str:
    """MJCF text of robot ``name`` (one of :data:`ROBOT_NAMES`) with a straight tool [m].

    Raises:
        ConfigurationError: for an unknown name or a tool length outside ``[0, 0.5]`` m.
    """
    if name not in GENERATORS:
        raise ConfigurationError(f"unknown robot {name!r}; accepted are {ROBOT_NAMES}")
    return GENERATORS[name](tool_length)


def asset_path(name: str) -> Path:
    """Path of robot ``name``'s shipped MJCF file (generated with the default tool)."""
    robot_mjcf(name)  # checks the name
    return ASSETS / ("lwr4plus.xml" if name == "lwr4plus" else f"{name}.xml")


#: What the envs' ``robot`` kwarg accepts: a name of :data:`ROBOT_NAMES`, the path of an MJCF file, or a model.
RobotSpec = str | Path | ArmModel


def load_robot(robot: RobotSpec = "lwr4plus", tool_length: float | None = None) -> ArmModel:
    """The robot ``robot`` names: a shipped one with a straight tool (``tool_length`` [m], default
    :data:`~bfr_gym.robot.lwr4.DEFAULT_TOOL_LENGTH`), or your own file or model, whose ``tcp`` site sets the
    tool (so ``tool_length`` must be ``None`` there).

    Raises:
        ConfigurationError: for an unknown name, an unreadable or invalid file, a tool length given with a
            file or model, or a robot that does not have 7 joints (what the envs' spaces are built for).
    """
    if isinstance(robot, ArmModel) or (isinstance(robot, Path) or str(robot).endswith(".xml")):
        if tool_length is not None:
            raise ConfigurationError(
                f"tool_length applies to the shipped robots {ROBOT_NAMES}; the tcp site of your robot file sets "
                f"its tool, got tool_length={tool_length!r}"
            )
        arm = robot if isinstance(robot, ArmModel) else ArmModel.from_file(robot)
    elif isinstance(robot, str) and robot in GENERATORS:
        arm = _shipped(robot, DEFAULT_TOOL_LENGTH if tool_length is None else float(tool_length))
    else:
        raise ConfigurationError(
            f"unknown robot {robot!r}; accepted are {ROBOT_NAMES}, the path of an MJCF file (*.xml) or an ArmModel"
        )
    if arm.n_joints != 7:
        raise ConfigurationError(
            f"robot {arm.name!r} has {arm.n_joints} joints; bfr_gym's controller and spaces are built for 7"
        )
    return arm


@lru_cache(maxsize=16)
def _shipped(name: str, tool_length: float) -> ArmModel:
    """Parsing the generated text costs ~10 ms; envs of one robot share the (immutable) result."""
    return ArmModel.from_mjcf(robot_mjcf(name, tool_length))
