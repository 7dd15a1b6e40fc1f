"""A 7-joint arm's MJCF model generated from its published Denavit-Hartenberg table.

The kinematics a manufacturer publishes is a DH table; the MJCF written here is the single file that MuJoCo,
pinocchio and :class:`bfr_gym.robot.arm_model.ArmModel` then read. Both conventions are accepted:

* ``standard`` (Denavit-Hartenberg): ``T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, joint ``i`` turns about
  ``z_{i-1}``;
* ``modified`` (Craig): ``T_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(q_i) Tz(d_i)``; a row then holds
  ``(a_{i-1}, alpha_{i-1}, d_i)``, as in Franka's documentation.

Each row becomes a body whose hinge turns about its local ``z`` axis; the fixed transform between two
joints is the table's. Link geometry (capsules between joint origins) and inertia (a solid cylinder per
link with the table's mass) are **approximate**: good for a gravity-compensated simulation, not for
identification.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.rotations import quat_from_matrix, rotation_about
from bfr_gym.errors import ConfigurationError

FloatArray = NDArray[np.float64]

#: Simulation time step of the generated models [s] (the LWR4+'s too).
TIMESTEP: Final = 0.001
#: Largest tool length accepted [m].
MAX_TOOL_LENGTH: Final = 0.5
#: Name of the MJCF ``<custom><numeric>`` that holds the joint velocity limits [rad/s] (MJCF has no field).
VELOCITY_LIMITS_NUMERIC: Final = "velocity_limits"
#: Height of the base housing when the first joint sits at the floor [m].
BASE_CLEARANCE: Final = 0.055


@dataclass(frozen=True)
class DHJoint:
    """One row of a DH table with the joint's limits.

    Attributes:
        a: Link length [m] (``a_i``; ``a_{i-1}`` in the modified convention).
        d: Link offset along the joint axis [m].
        alpha: Link twist [rad] (``alpha_i``; ``alpha_{i-1}`` in the modified convention).
        lower: Lower position limit [rad].
        upper: Upper position limit [rad].
        velocity_limit: Symmetric velocity limit [rad/s].
        effort_limit: Symmetric torque limit [N m].
        mass: Approximate mass of the link this joint moves [kg].
    """

    a: float
    d: float
    alpha: float
    lower: float
    upper: float
    velocity_limit: float
    effort_limit: float
    mass: float


@dataclass(frozen=True)
class DHArm:
    """A serial arm described by its DH table.

    Attributes:
        name: Model name written into the MJCF.
        convention: ``"standard"`` or ``"modified"`` (module docstring).
        joints: The rows, base to flange.
        joint_names: MJCF joint names, one per row.
        flange_offset: Flange distance along the last joint frame's ``z`` beyond the table's last
            transform [m].
        base_height: Height of the table's base frame above the floor [m].
        link_radius: Capsule radius per link [m].
        servo_kp: Position-servo stiffness per joint [N m/rad] (dynamic plant).
        servo_kv: Position-servo damping per joint [N m s/rad].
        armature: Reflected rotor inertia per joint [kg m^2].
    """

    name: str
    convention: Literal["standard", "modified"]
    joints: tuple[DHJoint, ...]
    joint_names: tuple[str, ...]
    flange_offset: float
    base_height: float
    link_radius: tuple[float, ...]
    servo_kp: tuple[float, ...]
    servo_kv: tuple[float, ...]
    armature: tuple[float, ...]

    def __post_init__(self) -> None:
        n = len(self.joints)
        sizes = {len(self.joint_names), len(self.link_radius), len(self.servo_kp), len(self.servo_kv),
                 len(self.armature)}  # fmt: skip
        if sizes != {n}:
            raise ConfigurationError(f"{self.name}: every per-joint tuple needs {n} entries")
        if self.convention not in ("standard", "modified"):
            raise ConfigurationError(f"{self.name}: convention must be 'standard' or 'modified'")
        for name, joint in zip(self.joint_names, self.joints, strict=True):
            if not joint.lower < joint.upper or joint.velocity_limit <= 0.0:
                raise ConfigurationError(f"{self.name}: joint {name} needs lower < upper and a positive speed")


def _transform(rotation: FloatArray, translation: FloatArray) -> FloatArray:
    result = np.eye(4)
    result[:3, :3], result[:3, 3] = rotation, translation
    return result


def _translate(x: float = 0.0, z: float = 0.0) -> FloatArray:
    return _transform(np.eye(3), np.array([x, 0.0, z]))


def fixed_transforms(arm: DHArm) -> list[FloatArray]:
    """The transforms ``F_0 .. F_n`` (each (4, 4), [m]) with flange pose ``F_0 Rz(q_1) F_1 ... Rz(q_n) F_n``
    in the world: ``F_0`` places the first joint, ``F_n`` the flange in the last joint's frame."""
    rows, n = arm.joints, len(arm.joints)
    base = _translate(z=arm.base_height)
    if arm.convention == "standard":
        after = [_translate(x=r.a, z=r.d) @ _transform(rotation_about("x", r.alpha), np.zeros(3)) for r in rows]
        frames = [base, *after]
    else:  # Rx(alpha_{i-1}) Tx(a_{i-1}) comes before joint i, Tz(d_i) after it (it commutes with Rz(q_i))
        before = [_transform(rotation_about("x", r.alpha), np.array([r.a, 0.0, 0.0])) @ _translate(z=r.d) for r in rows]
        frames = [base @ before[0], *before[1:], np.eye(4)]
    frames[n] = frames[n] @ _translate(z=arm.flange_offset)
    return frames


def _fmt(*values: float) -> str:
    return " ".join(f"{v:.17g}" for v in values)


def _pose_attributes(transform: FloatArray) -> str:
    return f'pos="{_fmt(*transform[:3, 3])}" quat="{_fmt(*quat_from_matrix(transform[:3, :3]))}"'


def _inset(index: int, radius: float) -> float:
    return radius + 0.005 + (BASE_CLEARANCE if index == 0 else 0.0)  # link 1 also clears the base housing


def _is_sphere(index: int, arm: DHArm, segment_end: FloatArray) -> bool:
    """Whether link ``index`` is too short for a capsule (e.g. two joint axes meet): a sphere round its joint."""
    return float(np.linalg.norm(segment_end)) <= 2.0 * _inset(index, arm.link_radius[index])


def _link(index: int, arm: DHArm, segment_end: FloatArray) -> str:
    """Geometry and approximate inertia of link ``index``: a capsule from its joint towards the next joint,
    short of both by its radius and a 5 mm gap (the joints' spheres are the links' ends), or a sphere."""
    radius, mass = arm.link_radius[index], arm.joints[index].mass
    length = float(np.linalg.norm(segment_end))
    material = "orange" if index % 2 == 0 else "grey"
    inset = _inset(index, radius)
    if _is_sphere(index, arm, segment_end):
        geom = f'<geom name="link{index + 1}" type="sphere" size="{radius}" material="{material}"/>'
        inertia = 0.4 * mass * radius**2
        return f'<inertial pos="0 0 0" mass="{mass:.17g}" diaginertia="{_fmt(inertia, inertia, inertia)}"/>{geom}'
    direction = segment_end / length
    start, end = direction * inset, segment_end - direction * (radius + 0.005)
    geom = (f'<geom name="link{index + 1}" type="capsule" fromto="{_fmt(*start, *end)}" '
            f'size="{radius}" material="{material}"/>')  # fmt: skip
    # A solid cylinder's largest moment about its centre, on all three axes: approximate and isotropic.
    inertia = mass * (3.0 * radius**2 + length**2) / 12.0
    centre = 0.5 * segment_end
    return f'<inertial pos="{_fmt(*centre)}" mass="{mass:.17g}" diaginertia="{_fmt(inertia, inertia, inertia)}"/>{geom}'


def _pillar(arm: DHArm, first_joint: FloatArray) -> str:
    """Where the first joint sits above the base housing (modified DH puts it at height d_1), a column from
    the housing up to it, turning with joint 1 as the real link 1 does."""
    height = float(first_joint[2, 3]) - BASE_CLEARANCE
    radius = arm.link_radius[0]
    if height <= 2.0 * radius:
        return ""
    return (f'<geom name="pillar" type="capsule" fromto="0 0 {radius - height:.17g} 0 0 {-radius - 0.005:.17g}" '
            f'size="{radius}" material="orange"/>')  # fmt: skip


def arm_mjcf(arm: DHArm, tool_length: float) -> str:
    """MJCF text of ``arm`` with a straight tool of ``tool_length`` [m] along the flange's ``z`` axis.

    The model has hinges ``arm.joint_names`` with the table's ranges, position servos ``servo_<joint>``
    (force-limited to the effort limits), ``gravcomp`` (the dynamic plant sets it to 0 and feeds gravity
    forward), sites ``flange`` and ``tcp``, a floor, and
    the velocity limits as ``<custom><numeric name="velocity_limits">``.

    Raises:
        ConfigurationError: if ``tool_length`` is not a finite number in ``[0, 0.5]`` m.
    """
    if not isinstance(tool_length, int | float) or not math.isfinite(tool_length) or not (
        0.0 <= tool_length <= MAX_TOOL_LENGTH
    ):
        raise ConfigurationError(
            f"tool_length must be a finite number in [0, {MAX_TOOL_LENGTH}] m, got {tool_length!r}"
        )
    frames, n = fixed_transforms(arm), len(arm.joints)
    flange = frames[n]
    tcp = flange @ _translate(z=tool_length)
    tool_geom = ""
    if tool_length > 0.0:
        tool_geom = (f'<geom name="tool" type="cylinder" fromto="{_fmt(*flange[:3, 3], *tcp[:3, 3])}" '
                     'size="0.015" material="steel"/>')  # fmt: skip
    body = (
        f'<site name="flange" {_pose_attributes(flange)} size="0.01" rgba="0 0 1 1"/>{tool_geom}'
        f'<site name="tcp" {_pose_attributes(tcp)} size="0.012" rgba="1 0 0 1"/>'
    )
    for index in reversed(range(n)):
        row, name = arm.joints[index], arm.joint_names[index]
        joint = (f'<joint name="{name}" axis="0 0 1" range="{_fmt(row.lower, row.upper)}" '
                 f'armature="{arm.armature[index]}" damping="0.5"/>')  # fmt: skip
        inner = joint + _link(index, arm, frames[index + 1][:3, 3]) + (_pillar(arm, frames[0]) if index == 0 else "")
        inner += body
        body = f'<body name="link{index + 1}" {_pose_attributes(frames[index])} gravcomp="1">{inner}</body>'
    actuators = "".join(
        f'<position name="servo_{name}" joint="{name}" kp="{kp}" kv="{kv}" forcelimited="true" '
        f'forcerange="{_fmt(-row.effort_limit, row.effort_limit)}"/>'
        for name, row, kp, kv in zip(arm.joint_names, arm.joints, arm.servo_kp, arm.servo_kv, strict=True)
    )
    speeds = _fmt(*(row.velocity_limit for row in arm.joints))
    base_top = BASE_CLEARANCE - 0.005
    # Around a sphere link (a wrist or shoulder where two axes meet) its neighbours' capsules overlap at
    # every angle, as the real housings nest: their contacts are not collisions.
    excluded = "".join(
        f'<exclude body1="link{index}" body2="link{index + 2}"/>'
        for index in range(1, n - 1)
        if _is_sphere(index, arm, frames[index + 1][:3, 3])
    )
    return f"""<mujoco model="{arm.name}">
  <!-- Generated by bfr_gym.robot.dh from its DH table; link geometry and inertia are approximate. -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{TIMESTEP}" integrator="implicitfast"/>
  <visual><headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3"/><global offwidth="1280" offheight="960"/></visual>
  <custom><numeric name="{VELOCITY_LIMITS_NUMERIC}" size="{n}" data="{speeds}"/></custom>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.25 0.27 0.3" rgb2="0.32 0.34 0.38"
      width="300" height="300"/>
    <material name="floor" texture="grid" texrepeat="8 8" reflectance="0.1"/>
    <material name="orange" rgba="0.95 0.45 0.05 1"/>
    <material name="grey" rgba="0.6 0.6 0.62 1"/>
    <material name="steel" rgba="0.8 0.8 0.85 1"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="floor"/>
    <geom name="base" type="cylinder" fromto="0 0 0 0 0 {base_top:.17g}" size="0.08" material="grey"/>
    {body}
  </worldbody>
  <contact>{excluded}</contact>
  <actuator>{actuators}</actuator>
</mujoco>
"""
