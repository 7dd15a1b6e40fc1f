"""rerun-sdk logging of an obstacle episode's obstacles and clearance, beside :mod:`bfr_gym.recording`'s entities.

Import this module explicitly (it imports rerun). Under the run's prefix::

    {prefix}/world/obstacles/{sphere,capsule,box}   the episode's obstacles, static (solid, purple)
    {prefix}/world/clearance                        segment from the arm's nearest point to the nearest obstacle's,
                                                    per frame, cleared beyond the detection distance
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from bfr_gym.core.rotations import matrix_from_quat
from bfr_gym.envs.obstacles import Obstacle
from bfr_gym.recording import FRAME_PERIOD, TIMELINE, frame_indices

FloatArray = NDArray[np.float64]

_PURPLE: Final = (140, 51, 191)
_CLEARANCE: Final = (255, 140, 0)


def _xyzw(quat: FloatArray) -> FloatArray:
    """rerun's quaternion order (x, y, z, w) from MuJoCo's (w, x, y, z)."""
    return np.array([quat[1], quat[2], quat[3], quat[0]])


def log_obstacles(
    prefix: str,
    obstacles: Sequence[Obstacle],
    time: FloatArray,
    clearance: FloatArray,
    *,
    frame_period: float = FRAME_PERIOD,
    recording: rr.RecordingStream | None = None,
) -> None:
    """Log ``obstacles`` (static) and the clearance segment at the frames :mod:`bfr_gym.recording` draws.

    Args:
        prefix: The run's entity prefix (as given to :func:`bfr_gym.recording.log_trajectory`).
        obstacles: The episode's obstacles.
        time: Time of each row [s] (N,).
        clearance: Per row the arm's and the obstacle's nearest points ``(from, to)`` [m] (N, 6), NaN where no
            obstacle is within the detection distance.
        frame_period: Period of the 3-D frames [s].
        recording: Stream to log to; default the current one.
    """
    world = f"{prefix}/world/obstacles"
    for kind in ("sphere", "capsule", "box"):
        chosen = [o for o in obstacles if o.kind == kind]
        if not chosen:
            continue
        quats = [_xyzw(o.quat) for o in chosen]
        if kind == "sphere":
            shape: rr.AsComponents = rr.Ellipsoids3D(
                centers=[o.position for o in chosen], half_sizes=[[o.size[0]] * 3 for o in chosen],
                colors=[_PURPLE], fill_mode="solid",
            )  # fmt: skip
        elif kind == "capsule":  # rerun's capsule starts at its translation and runs along its +z
            ends = [o.position - o.size[1] * matrix_from_quat(o.quat)[:, 2] for o in chosen]
            shape = rr.Capsules3D(
                lengths=[2.0 * o.size[1] for o in chosen], radii=[o.size[0] for o in chosen], translations=ends,
                quaternions=quats, colors=[_PURPLE], fill_mode="solid",
            )  # fmt: skip
        else:
            shape = rr.Boxes3D(
                centers=[o.position for o in chosen], half_sizes=[o.size for o in chosen], quaternions=quats,
                colors=[_PURPLE], fill_mode="solid",
            )  # fmt: skip
        rr.log(f"{world}/{kind}", shape, static=True, recording=recording)
    for row in frame_indices(time, frame_period):
        rr.set_time(TIMELINE, duration=float(time[row]), recording=recording)
        segment = clearance[row]
        if np.all(np.isfinite(segment)):
            line = rr.LineStrips3D([segment.reshape(2, 3)], radii=0.004, colors=[_CLEARANCE])
            rr.log(f"{prefix}/world/clearance", line, recording=recording)
        else:
            rr.log(f"{prefix}/world/clearance", rr.Clear(recursive=False), recording=recording)
