"""What a robot can reach, read off its chain: cheap necessary tests before inverse kinematics.

The task sampler and the path checks use these instead of constants of one robot. The chain is taken as a
shoulder (joint 2), an elbow (joint 4) and a wrist (joint 6) with the TCP fixed in the wrist's frame past
it, which is exact for spherical wrists (LWR4+, iiwa) and a close approximation for offset ones (Panda).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

from bfr_gym.robot.arm_model import ArmModel
from bfr_gym.robot.chain import compiled_chain, forward_kinematics

FloatArray = NDArray[np.float64]
SHOULDER_JOINT, ELBOW_JOINT, WRIST_JOINT = 1, 3, 5
#: Samples of the elbow's range when measuring the wrist distances.
ELBOW_SAMPLES: Final = 241
#: The wrist range the sampler accepts lies this fraction inside the stretched arm's reach.
STRETCH_MARGIN: Final = 0.99


@dataclass(frozen=True)
class ArmReach:
    """Attributes:
    shoulder: Joint 2's origin in the world [m] (3,) (joint 1 turns about the vertical through it).
    wrist_in_tcp: Joint 6's origin in the TCP frame [m] (3,).
    elbow_reach: Smallest and largest shoulder-to-wrist distance over the elbow's range [m].
    wrist_range: Shoulder-to-wrist distances the sampler accepts [m]: :attr:`elbow_reach` rounded inwards
        to whole centimetres, the upper end 1 % inside full stretch.
    tcp_reach: Largest shoulder-to-TCP distance [m].
    exact: Whether the shoulder-to-wrist distance depends on the elbow alone and the wrist sits still in
        the TCP frame (checked at random configurations): then :attr:`elbow_reach` bounds every pose, which
        an infeasibility proof may use; otherwise the tests are only heuristics.
    """

    shoulder: FloatArray
    wrist_in_tcp: FloatArray
    elbow_reach: tuple[float, float]
    wrist_range: tuple[float, float]
    tcp_reach: float
    exact: bool

    @classmethod
    def of(cls, arm: ArmModel) -> ArmReach:
        chain, fixed = compiled_chain(arm.chain), arm.chain.fixed
        tail = fixed[WRIST_JOINT + 1]
        for transform in fixed[WRIST_JOINT + 2 :]:
            tail = tail @ transform  # joint 6's frame to the TCP, with joints 6 and 7 at zero
        wrist_in_tcp = -tail[:3, :3].T @ tail[:3, 3]
        q = np.zeros(arm.n_joints)
        distances, shoulder = [], np.zeros(3)
        elbow_angles = np.linspace(arm.lower[ELBOW_JOINT], arm.upper[ELBOW_JOINT], ELBOW_SAMPLES)
        if arm.lower[ELBOW_JOINT] < 0.0 < arm.upper[ELBOW_JOINT]:
            elbow_angles = np.append(elbow_angles, 0.0)
        for angle in elbow_angles:
            q[ELBOW_JOINT] = angle
            joints = forward_kinematics(q, chain)[2]
            shoulder = joints[SHOULDER_JOINT]
            distances.append(float(np.linalg.norm(joints[WRIST_JOINT] - shoulder)))
        nearest, farthest = min(distances), max(distances)
        wrist_range = (math.ceil(100.0 * nearest) / 100.0, math.floor(100.0 * STRETCH_MARGIN * farthest) / 100.0)
        reach = farthest + float(np.linalg.norm(wrist_in_tcp))
        exact = _wrist_is_exact(arm, chain, wrist_in_tcp)
        return cls(shoulder.copy(), wrist_in_tcp, (nearest, farthest), wrist_range, reach, exact)

    def wrist_centre(self, position: FloatArray, rotation: FloatArray) -> FloatArray:
        """Where the wrist is when the TCP is at ``position`` (3,) [m] with ``rotation`` (3, 3)."""
        result: FloatArray = position + rotation @ self.wrist_in_tcp
        return result

    def wrist_reachable(self, position: FloatArray, rotation: FloatArray) -> bool:
        """Necessary for a TCP pose to be reachable: the wrist within :attr:`wrist_range` of the shoulder."""
        distance = float(np.linalg.norm(self.wrist_centre(position, rotation) - self.shoulder))
        return self.wrist_range[0] <= distance <= self.wrist_range[1]


def _wrist_is_exact(arm: ArmModel, chain: FloatArray, wrist_in_tcp: FloatArray) -> bool:
    rng = np.random.default_rng(0)  # a fixed probe, not the task's randomness
    for q in rng.uniform(arm.lower, arm.upper, size=(8, arm.n_joints)):
        p, rotation, joints, _ = forward_kinematics(q, chain)
        straight = q.copy()
        straight[np.arange(arm.n_joints) != ELBOW_JOINT] = 0.0
        elbow_only = forward_kinematics(straight, chain)[2]
        distance = np.linalg.norm(joints[WRIST_JOINT] - joints[SHOULDER_JOINT])
        if abs(distance - np.linalg.norm(elbow_only[WRIST_JOINT] - elbow_only[SHOULDER_JOINT])) > 1e-9:
            return False
        if np.linalg.norm(p + rotation @ wrist_in_tcp - joints[WRIST_JOINT]) > 1e-9:
            return False
    return True
