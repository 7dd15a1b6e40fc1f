"""KUKA LWR4+ parameter table: the single source of the robot's geometry and limits.

Everything else (the MJCF model read by MuJoCo and pinocchio, the limit vectors used by the
controller) is generated from :data:`LWR4_JOINTS`. Kinematic offsets, joint axes and limits are the
public values of the ``lwr_description`` URDF; the chain is equivalent to the standard-DH model with
``d = [0.3105, 0, 0.4, 0, 0.39, 0, 0.078] m`` and ``alpha = [pi/2, -pi/2, -pi/2, pi/2, pi/2, -pi/2, 0]``.

Inertial values are **approximate**: no authoritative public set exists. They are plausible masses
(about 16 kg in all) spread as solid cylinders over each link, good enough for a dynamic simulation
with model-based gravity and inertia feed-forward, not for identification.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

#: Number of joints of the arm.
N_JOINTS: Final = 7
#: Distance from the flange to the tool-centre point used when none is given [m].
DEFAULT_TOOL_LENGTH: Final = 0.12
#: Height of the first joint above the floor: the base housing [m].
BASE_HEIGHT: Final = 0.11


@dataclass(frozen=True)
class JointSpec:
    """One row of the parameter table.

    Attributes:
        name: Joint name used in MJCF and pinocchio (``a1`` ... ``a7``).
        offset: Position of this joint's origin in the previous body's frame [m], shape (3,).
        axis: Joint axis in the body frame (unit vector), shape (3,).
        position_limit: Symmetric position limit ``|q| <= position_limit`` [rad].
        velocity_limit: Symmetric velocity limit [rad/s].
        effort_limit: Symmetric torque limit [N m].
        mass: Approximate link mass [kg].
        link_length: Length of the link geometry from this joint towards the next one [m].
    """

    name: str
    offset: tuple[float, float, float]
    axis: tuple[float, float, float]
    position_limit: float
    velocity_limit: float
    effort_limit: float
    mass: float
    link_length: float


_DEG = np.pi / 180.0

#: The table. Offsets chain along z at q = 0 (the arm stands upright); the flange is 0.078 m past a7.
LWR4_JOINTS: Final[tuple[JointSpec, ...]] = (
    JointSpec("a1", (0, 0, BASE_HEIGHT), (0, 0, 1), 170 * _DEG, 110 * _DEG, 176, 2.7, 0.2005),
    JointSpec("a2", (0, 0, 0.2005), (0, -1, 0), 120 * _DEG, 110 * _DEG, 176, 2.7, 0.20),
    JointSpec("a3", (0, 0, 0.20), (0, 0, 1), 170 * _DEG, 128 * _DEG, 100, 2.5, 0.20),
    JointSpec("a4", (0, 0, 0.20), (0, 1, 0), 120 * _DEG, 128 * _DEG, 100, 2.5, 0.20),
    JointSpec("a5", (0, 0, 0.20), (0, 0, 1), 170 * _DEG, 204 * _DEG, 100, 1.7, 0.19),
    JointSpec("a6", (0, 0, 0.19), (0, -1, 0), 120 * _DEG, 184 * _DEG, 38, 1.6, 0.0),
    JointSpec("a7", (0, 0, 0.0), (0, 0, 1), 170 * _DEG, 184 * _DEG, 38, 0.3, 0.078),
)

#: Flange offset from the a7 origin along its z axis [m].
FLANGE_OFFSET: Final = 0.078

#: Standard-DH parameters of the same chain (a = 0 for every joint), used to cross-check the model.
DH_D: Final = (0.3105, 0.0, 0.4, 0.0, 0.39, 0.0, 0.078)
DH_ALPHA: Final = (np.pi / 2, -np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, 0.0)


def joint_names() -> tuple[str, ...]:
    """Joint names in chain order, shape (7,)."""
    return tuple(j.name for j in LWR4_JOINTS)


def position_limits() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Lower and upper joint position limits [rad], each shape (7,)."""
    upper = np.array([j.position_limit for j in LWR4_JOINTS])
    return -upper, upper


def velocity_limits() -> NDArray[np.float64]:
    """Symmetric joint velocity limits [rad/s], shape (7,)."""
    return np.array([j.velocity_limit for j in LWR4_JOINTS])


def effort_limits() -> NDArray[np.float64]:
    """Symmetric joint torque limits [N m], shape (7,)."""
    return np.array([j.effort_limit for j in LWR4_JOINTS], dtype=float)
