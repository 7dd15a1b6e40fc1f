"""The robots shipped with bfr_gym, by name: each is one generated MJCF file (:mod:`bfr_gym.robot.arm_model`).

Add a robot by adding its generator here (a DH table for :func:`bfr_gym.robot.dh.arm_mjcf`, or any function
returning MJCF text with a ``tcp`` site), or use :meth:`bfr_gym.robot.arm_model.ArmModel.from_file` on
your own file.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Final

from bfr_gym.errors import ConfigurationError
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
