"""Generate the LWR4+ MJCF model from the parameter table.

MuJoCo (simulation, rendering, contacts) and pinocchio (the controller's kinematics) both read the
string produced here, so the two can never disagree on geometry or limits.
"""

from __future__ import annotations

import math
from pathlib import Path

from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.dh import VELOCITY_LIMITS_NUMERIC
from bfr_gym.robot.lwr4 import DEFAULT_TOOL_LENGTH, FLANGE_OFFSET, LWR4_JOINTS, JointSpec

#: Path of the model shipped for viewing (``python -m mujoco.viewer --mjcf=...``), default tool.
ASSET_PATH = Path(__file__).resolve().parent.parent / "assets" / "lwr4plus.xml"

#: Capsule radius of each link [m].
_LINK_RADIUS = (0.07, 0.07, 0.065, 0.065, 0.06, 0.055, 0.04)
#: Servo gains of the position actuators: stiffness [N m/rad] and damping [N m s/rad].
SERVO_KP = (3000.0, 3000.0, 1500.0, 1500.0, 600.0, 300.0, 150.0)
SERVO_KV = (150.0, 150.0, 60.0, 60.0, 20.0, 10.0, 4.0)
#: Reflected rotor inertia per joint [kg m^2]: the LWR's harmonic drives make it large.
_ARMATURE = (0.2, 0.2, 0.1, 0.1, 0.05, 0.02, 0.02)
#: Simulation time step [s].
TIMESTEP = 0.001
#: Largest tool length accepted [m].
MAX_TOOL_LENGTH = 0.5
#: Largest image (height, width) [pixels] the model's offscreen buffer renders.
OFFSCREEN_SIZE = (960, 1280)


def _fmt(*values: float) -> str:
    return " ".join(f"{v:.17g}" for v in values)


def _inertial(spec: JointSpec, radius: float) -> str:
    """Solid-cylinder (or sphere, for zero length) inertia of a link: approximate values."""
    m, length = spec.mass, spec.link_length
    if length > 0.0:
        ixx = m * (3 * radius**2 + length**2) / 12.0
        izz = m * radius**2 / 2.0
        com = length / 2.0
    else:
        ixx = izz = 0.4 * m * radius**2
        com = 0.0
    return f'<inertial pos="0 0 {com:.17g}" mass="{m:.17g}" diaginertia="{_fmt(ixx, ixx, izz)}"/>'


def _link_geoms(index: int, spec: JointSpec, radius: float) -> list[str]:
    name = f"link{index + 1}"
    if index == 0:
        # Starts above the base housing so the two never touch.
        return [
            f'<geom name="{name}" type="capsule" fromto="0 0 {radius + 0.005:.17g} 0 0 '
            f'{spec.link_length:.17g}" size="{radius}" material="orange"/>'
        ]
    if index == len(LWR4_JOINTS) - 1:
        return [
            f'<geom name="{name}" type="cylinder" fromto="0 0 0.03 0 0 {FLANGE_OFFSET}" '
            f'size="{radius}" material="grey"/>'
        ]
    if spec.link_length == 0.0:
        return [f'<geom name="{name}" type="sphere" size="{radius}" material="grey"/>']
    return [
        f'<geom name="{name}" type="capsule" fromto="0 0 0 0 0 {spec.link_length:.17g}" '
        f'size="{radius}" material="{"orange" if index % 2 == 0 else "grey"}"/>'
    ]


def lwr4_mjcf(tool_length: float = DEFAULT_TOOL_LENGTH) -> str:
    """MJCF text of the LWR4+ with a straight tool.

    Args:
        tool_length: Distance from the flange to the tool-centre point (site ``tcp``) along the
            flange z axis [m], in ``[0, 0.5]``.

    Returns:
        The model as an XML string: joints ``a1``..``a7`` with the table's limits, position servos
        ``servo_a1``..``servo_a7`` (force-limited to the effort limits), ``gravcomp`` on every link (for
        MuJoCo users; the dynamic plant sets it to 0 and feeds gravity forward), sites ``flange`` and ``tcp``,
        and a floor.

    Raises:
        ConfigurationError: if ``tool_length`` is not a finite number in ``[0, 0.5]`` m.
    """
    if (
        not isinstance(tool_length, (int, float))
        or not math.isfinite(tool_length)
        or not (0.0 <= tool_length <= MAX_TOOL_LENGTH)
    ):
        raise ConfigurationError(
            f"tool_length must be a finite number in [0, {MAX_TOOL_LENGTH}] m, got {tool_length!r}"
        )
    tool_geom = ""
    if tool_length > 0.0:
        tool_geom = (
            f'<geom name="tool" type="cylinder" fromto="0 0 {FLANGE_OFFSET} 0 0 '
            f'{FLANGE_OFFSET + tool_length:.17g}" size="0.015" material="steel"/>'
        )
    # Nest the bodies from the flange back to the base.
    body = (
        f'<site name="flange" pos="0 0 {FLANGE_OFFSET}" size="0.01" rgba="0 0 1 1"/>'
        f'{tool_geom}<site name="tcp" pos="0 0 {FLANGE_OFFSET + tool_length:.17g}" size="0.012" '
        'rgba="1 0 0 1"/>'
    )
    for index in reversed(range(len(LWR4_JOINTS))):
        spec, radius = LWR4_JOINTS[index], _LINK_RADIUS[index]
        joint = (
            f'<joint name="{spec.name}" axis="{_fmt(*spec.axis)}" range="'
            f'{_fmt(-spec.position_limit, spec.position_limit)}" armature="{_ARMATURE[index]}" '
            'damping="0.5"/>'
        )
        inner = "".join([joint, _inertial(spec, radius), *_link_geoms(index, spec, radius), body])
        body = f'<body name="link{index + 1}" pos="{_fmt(*spec.offset)}" gravcomp="1">{inner}</body>'
    actuators = "".join(
        f'<position name="servo_{s.name}" joint="{s.name}" kp="{kp}" kv="{kv}" '
        f'forcelimited="true" forcerange="{_fmt(-s.effort_limit, s.effort_limit)}"/>'
        for s, kp, kv in zip(LWR4_JOINTS, SERVO_KP, SERVO_KV, strict=True)
    )
    n = len(LWR4_JOINTS)
    speeds = _fmt(*(s.velocity_limit for s in LWR4_JOINTS))  # MJCF has no velocity-limit field
    offscreen = f'offwidth="{OFFSCREEN_SIZE[1]}" offheight="{OFFSCREEN_SIZE[0]}"'
    return f"""<mujoco model="kuka_lwr4plus">
  <!-- Generated by bfr_gym.robot.mjcf from bfr_gym.robot.lwr4; inertial values are approximate. -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{TIMESTEP}" integrator="implicitfast"/>
  <visual><headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3"/><global {offscreen}/></visual>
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
    <geom name="base" type="cylinder" fromto="0 0 0 0 0 0.1" size="0.08" material="grey"/>
    {body}
  </worldbody>
  <contact><exclude body1="link{n - 2}" body2="link{n}"/></contact>
  <actuator>{actuators}</actuator>
</mujoco>
"""
