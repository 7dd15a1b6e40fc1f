"""Pinocchio kinematics of a robot (:class:`~bfr_gym.robot.arm_model.ArmModel`) at a named frame (TCP by default)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.arm_model import ArmModel, JointChain
from bfr_gym.robot.catalog import load_robot
from bfr_gym.validation import finite_array

#: Frames of the model that :class:`Kinematics` can be attached to.
FRAME_NAMES = ("tcp", "flange")


def build_pinocchio_model(mjcf: str) -> pin.Model:
    """Parse MJCF text into a pinocchio model whose velocity and effort limits come from the same text
    (:meth:`bfr_gym.robot.arm_model.ArmModel.pinocchio_model`)."""
    return ArmModel.from_mjcf(mjcf).pinocchio_model()


class Kinematics:
    """Owns a pinocchio ``Model``/``Data`` pair and the kinematics at one frame.

    Call :meth:`update` with a configuration; it runs forward kinematics and the frame Jacobian once
    (``pin.computeFrameJacobian``, which also updates ``data.oMf`` of the frame). The getters then read
    from that cache without recomputing.

    Args:
        arm: The robot; ``None`` for the LWR4+ with its default tool (:func:`bfr_gym.robot.catalog.load_robot`).
        frame: Name of the frame to track, one of :data:`FRAME_NAMES` (a site of the robot's file).
    """

    def __init__(self, arm: ArmModel | None = None, frame: str = "tcp") -> None:
        if frame not in FRAME_NAMES:
            raise ConfigurationError(f"unknown frame {frame!r}; accepted frames are {FRAME_NAMES}")
        if arm is None:
            arm = load_robot()
        if not isinstance(arm, ArmModel):
            raise ConfigurationError(
                f"Kinematics takes an ArmModel (bfr_gym.robot.catalog.load_robot(name, tool_length)), got {arm!r}"
            )
        self.arm = arm
        #: The chain from the world to :attr:`frame`, which the compiled kernels walk.
        self.chain: JointChain = arm.chain if frame == "tcp" else arm.chain_to(frame)
        self.model = arm.pinocchio_model()
        self.data = self.model.createData()
        self.frame = frame
        self._frame_id = self.model.getFrameId(frame)
        self._probe = self.model.createData()  # for pose_at(), so that it leaves the cache alone
        self._q = np.zeros(self.model.nq)
        self._jacobian = np.zeros((6, self.model.nv))
        self.update(self._q)

    @property
    def n_joints(self) -> int:
        """Number of joints (7)."""
        return int(self.model.nq)

    def update(self, q: ArrayLike) -> None:
        """Run forward kinematics and the frame Jacobian at ``q``.

        Args:
            q: Joint positions [rad], shape (7,), finite.

        Raises:
            InputError: if ``q`` has another shape or contains NaN/inf.
        """
        self._q = finite_array("q", q, (self.n_joints,))
        self._jacobian = pin.computeFrameJacobian(
            self.model, self.data, self._q, self._frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )

    @property
    def q(self) -> NDArray[np.float64]:
        """Configuration of the last :meth:`update` [rad], shape (7,)."""
        return self._q.copy()

    def position(self) -> NDArray[np.float64]:
        """Frame position in the world [m], shape (3,)."""
        return np.array(self.data.oMf[self._frame_id].translation)

    def rotation(self) -> NDArray[np.float64]:
        """Frame orientation as a rotation matrix (world from frame), shape (3, 3)."""
        return np.array(self.data.oMf[self._frame_id].rotation)

    def quaternion(self) -> NDArray[np.float64]:
        """Frame orientation as a unit quaternion in (w, x, y, z) order, shape (4,), with w >= 0."""
        xyzw = pin.Quaternion(self.data.oMf[self._frame_id].rotation).coeffs()
        wxyz = np.array([xyzw[3], xyzw[0], xyzw[1], xyzw[2]])
        return wxyz if wxyz[0] >= 0.0 else -wxyz

    def jacobian(self) -> NDArray[np.float64]:
        """Geometric Jacobian at the frame, ``LOCAL_WORLD_ALIGNED``: rows (v_x, v_y, v_z, w_x, w_y, w_z)
        in world axes [m/s or rad/s per rad/s], shape (6, 7)."""
        return self._jacobian.copy()

    def pose_at(self, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Frame position [m] (3,) and rotation (3, 3) at ``q`` (7,), without changing :meth:`update`'s cache.

        ``q`` is trusted here (no validation): this is the controller's inner loop.
        """
        pin.forwardKinematics(self.model, self._probe, q)
        placement = pin.updateFramePlacement(self.model, self._probe, self._frame_id)
        return np.array(placement.translation), np.array(placement.rotation)

    def position_limits(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Lower and upper joint position limits [rad], each shape (7,)."""
        return np.array(self.model.lowerPositionLimit), np.array(self.model.upperPositionLimit)

    def velocity_limits(self) -> NDArray[np.float64]:
        """Symmetric joint velocity limits [rad/s], shape (7,)."""
        return np.array(self.model.velocityLimit)
