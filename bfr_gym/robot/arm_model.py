"""A robot read from one MJCF file: a chain of hinge joints ending at a ``tcp`` site.

Everything the controller and the envs need about a robot comes from that file: the joint names and
position limits (``range``), the velocity limits (``<custom><numeric name="velocity_limits">``, since MJCF
has no field for them), the torque limits (the joints' servos' ``forcerange``), the kinematic chain as
fixed transforms and joint axes, and the pinocchio model. Adding a robot is writing that file (or a DH
table, :mod:`bfr_gym.robot.dh`).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from bfr_gym.core.rotations import axis_angle_matrix
from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.dh import VELOCITY_LIMITS_NUMERIC

FloatArray = NDArray[np.float64]
#: Name of the site at the tool-centre point that every robot file must have.
TCP_SITE = "tcp"


class JointChain(NamedTuple):
    """The kinematics of an ``n``-joint chain: ``T_tcp = F_0 R_0(q_0) F_1 ... R_{n-1}(q_{n-1}) F_n``.

    Attributes:
        fixed: ``F_0 .. F_n`` (n + 1, 4, 4) [m]: ``F_0`` from the world to joint 0's frame, ``F_i`` from
            joint ``i - 1``'s frame to joint ``i``'s, ``F_n`` to the TCP; each joint frame's origin lies
            on its axis.
        axes: Unit joint axes in their joint frames (n, 3); ``R_i(q)`` turns by ``q`` [rad] about axis ``i``.
    """

    fixed: FloatArray
    axes: FloatArray


@dataclass(frozen=True)
class ArmModel:
    """A robot from its MJCF text (:meth:`from_mjcf`) or file (:meth:`from_file`).

    Attributes:
        name: The model's name.
        mjcf: The MJCF text everything here was read from.
        joint_names: Hinge names, base to tip (n,).
        lower: Lower position limits [rad] (n,).
        upper: Upper position limits [rad] (n,).
        velocity_limits: Symmetric velocity limits [rad/s] (n,).
        effort_limits: Symmetric torque limits [N m] (n,); ``inf`` where the file sets none.
        chain: The kinematic chain to the TCP.
    """

    name: str
    mjcf: str
    joint_names: tuple[str, ...]
    lower: FloatArray
    upper: FloatArray
    velocity_limits: FloatArray
    effort_limits: FloatArray
    chain: JointChain

    @classmethod
    def from_file(cls, path: str | Path) -> ArmModel:
        """Read the robot from an MJCF file (one that includes no other files)."""
        try:
            text = Path(path).read_text()
        except OSError as error:
            raise ConfigurationError(f"cannot read the robot file {str(path)!r}: {error}") from None
        return cls.from_mjcf(text)

    @classmethod
    def from_mjcf(cls, mjcf: str) -> ArmModel:
        """Read the robot from MJCF text.

        Raises:
            ConfigurationError: if MuJoCo cannot load it, or it is not a single chain of limited hinges from
                the world to a ``tcp`` site with velocity limits for each.
        """
        try:
            model = mujoco.MjModel.from_xml_string(mjcf)
        except ValueError as error:
            raise ConfigurationError(f"MuJoCo cannot load the robot's MJCF: {error}") from None
        joints = _chain_joints(model)
        names = tuple(model.joint(j).name for j in joints)
        limited = model.jnt_limited[joints].astype(bool)
        if not limited.all():
            unlimited = [name for name, ok in zip(names, limited, strict=True) if not ok]
            raise ConfigurationError(f'joints {unlimited} have no range: every hinge needs range="lower upper" [rad]')
        lower, upper = model.jnt_range[joints, 0].copy(), model.jnt_range[joints, 1].copy()
        return cls(
            name=bytes(model.names).split(b"\0", 1)[0].decode() or "robot",  # the model name comes first
            mjcf=mjcf,
            joint_names=names,
            lower=lower,
            upper=upper,
            velocity_limits=_velocity_limits(model, len(joints)),
            effort_limits=_effort_limits(model, joints),
            chain=_joint_chain(model, joints),
        )

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def chain_to(self, site: str) -> JointChain:
        """The chain from the world to another site of the file (its last transform ends there)."""
        model = mujoco.MjModel.from_xml_string(self.mjcf)
        return _joint_chain(model, _chain_joints(model), _site(model, site))

    def tcp_pose(self, q: ArrayLike) -> FloatArray:
        """TCP pose in the world (4, 4) [m] at ``q`` (n,) [rad], from :attr:`chain`."""
        transform = self.chain.fixed[0].copy()
        for angle, axis, fixed in zip(np.asarray(q, dtype=float), self.chain.axes, self.chain.fixed[1:], strict=True):
            turn = np.eye(4)
            turn[:3, :3] = axis_angle_matrix(axis, float(angle))
            transform = transform @ turn @ fixed
        result: FloatArray = transform
        return result

    def pinocchio_model(self) -> pin.Model:
        """The pinocchio model of the same file, with its velocity and torque limits set from it (pinocchio
        reads MJCF only from a path and leaves those limits infinite)."""
        fd, path = tempfile.mkstemp(suffix=".xml", prefix="bfr_gym_")
        try:
            with os.fdopen(fd, "w") as file:
                file.write(self.mjcf)
            model = pin.buildModelFromMJCF(path)
        finally:
            os.unlink(path)
        if tuple(model.names)[1:] != self.joint_names:
            raise ConfigurationError(f"pinocchio reads joints {tuple(model.names)[1:]}, MuJoCo {self.joint_names}")
        model.velocityLimit = self.velocity_limits.copy()
        model.effortLimit = self.effort_limits.copy()
        return model


def _site(model: mujoco.MjModel, name: str = TCP_SITE) -> int:
    site = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name))
    if site < 0:
        where = " at the tool-centre point" if name == TCP_SITE else ""
        raise ConfigurationError(f"the robot's MJCF has no site named {name!r}{where}")
    return site


def _chain_bodies(model: mujoco.MjModel) -> list[int]:
    """Body ids from the world's child down to the ``tcp`` site's body."""
    bodies, body = [], int(model.site_bodyid[_site(model)])
    while body != 0:
        bodies.append(body)
        body = int(model.body_parentid[body])
    return bodies[::-1]


def _chain_joints(model: mujoco.MjModel) -> list[int]:
    """The hinge ids from the world to the body of the ``tcp`` site, which must be all of the model's joints."""
    joints: list[int] = []
    for body in _chain_bodies(model):
        start, count = int(model.body_jntadr[body]), int(model.body_jntnum[body])
        if count > 1:
            name = model.body(body).name
            raise ConfigurationError(f"body {name!r} has {count} joints; one hinge per body is accepted")
        joints.extend(range(start, start + count))
    kinds = {model.joint(j).name: int(model.jnt_type[j]) for j in joints}
    if any(kind != mujoco.mjtJoint.mjJNT_HINGE for kind in kinds.values()):
        raise ConfigurationError(f"only hinge joints are accepted on the chain; types: {kinds}")
    if len(joints) != model.njnt or not joints:
        raise ConfigurationError(
            f"the model has {model.njnt} joints, {len(joints)} of them on the chain from the world to the "
            f"{TCP_SITE!r} site: a robot file holds one serial arm and nothing else that moves"
        )
    return joints


def _velocity_limits(model: mujoco.MjModel, n: int) -> FloatArray:
    numeric = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, VELOCITY_LIMITS_NUMERIC)
    if numeric < 0 or int(model.numeric_size[numeric]) != n:
        raise ConfigurationError(
            f'the robot\'s MJCF needs <custom><numeric name="{VELOCITY_LIMITS_NUMERIC}" size="{n}" data="..."/>'
            "</custom> with one velocity limit [rad/s] per joint (MJCF has no velocity-limit field)"
        )
    start = int(model.numeric_adr[numeric])
    speeds = np.array(model.numeric_data[start : start + n], dtype=float)
    if not (np.all(np.isfinite(speeds)) and np.all(speeds > 0.0)):
        raise ConfigurationError(f"velocity limits must be positive and finite [rad/s], got {speeds.tolist()}")
    return speeds


def _effort_limits(model: mujoco.MjModel, joints: list[int]) -> FloatArray:
    """Per joint the force range of the actuator on it, else the joint's own ``actuatorfrcrange``, else inf."""
    efforts = np.full(len(joints), np.inf)
    for k, joint in enumerate(joints):
        if model.jnt_actfrclimited[joint]:
            efforts[k] = float(np.max(np.abs(model.jnt_actfrcrange[joint])))
        for actuator in range(model.nu):
            if int(model.actuator_trnid[actuator, 0]) == joint and model.actuator_forcelimited[actuator]:
                efforts[k] = float(np.max(np.abs(model.actuator_forcerange[actuator])))
    return efforts


def _transform(position: FloatArray, quaternion: FloatArray) -> FloatArray:
    result = np.eye(4)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quaternion)
    result[:3, :3], result[:3, 3] = mat.reshape(3, 3), position
    return result


def _translation(offset: FloatArray) -> FloatArray:
    result = np.eye(4)
    result[:3, 3] = offset
    return result


def _joint_chain(model: mujoco.MjModel, joints: list[int], site: int | None = None) -> JointChain:
    """Fold each body's pose in its parent and the joint anchors into the ``F_i`` of :class:`JointChain`,
    ending at ``site`` (the TCP by default), which must sit on the chain's last body."""
    site = _site(model) if site is None else site
    if int(model.site_bodyid[site]) != int(model.site_bodyid[_site(model)]):
        raise ConfigurationError(f"site {model.site(site).name!r} is not on the body of the {TCP_SITE!r} site")
    fixed, axes, pending = [], [], np.eye(4)
    for body in _chain_bodies(model):
        pending = pending @ _transform(model.body_pos[body], model.body_quat[body])
        for joint in range(int(model.body_jntadr[body]), int(model.body_jntadr[body] + model.body_jntnum[body])):
            anchor = np.array(model.jnt_pos[joint])
            fixed.append(pending @ _translation(anchor))
            axes.append(np.array(model.jnt_axis[joint]) / np.linalg.norm(model.jnt_axis[joint]))
            pending = _translation(-anchor)
    fixed.append(pending @ _transform(model.site_pos[site], model.site_quat[site]))
    assert len(axes) == len(joints)
    return JointChain(np.array(fixed), np.array(axes))
