"""The env's measurement, compiled: the observation (:mod:`bfr_gym.envs.observation`) and the info values.

Per agent step the env needs the deviation and its bounds, joint margins, the target, the TCP pose and
the 62-entry observation. In Python these cost more than the 20 control steps before them; here they
are one call that reuses the control loop's kinematics cache.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numpy.typing import NDArray

from bfr_gym.control.inputs import KernelInputs, row_of
from bfr_gym.control.loop import deviation_into
from bfr_gym.core.jit import jit
from bfr_gym.core.rotations import quat_into
from bfr_gym.envs.observation import BOUND_FLOOR, SIZE, SLICES, TRACKING_SCALE, WORKSPACE_SCALE

FloatArray = NDArray[np.float64]

#: Layout of the float64 measurement vector: name -> slice.
MEASUREMENT: Final[dict[str, slice]] = {}
_start = 0
for _name, _size in (
    ("deviation", 6),
    ("bound_lower", 6),
    ("bound_upper", 6),
    ("tracking_error", 2),
    ("bound_usage", 1),
    ("joint_margin", 1),
    ("progress", 1),
    ("ee_pos", 3),
    ("ee_quat", 4),
    ("target_pos", 3),
    ("target_quat", 4),
):
    MEASUREMENT[_name] = slice(_start, _start + _size)
    _start += _size
MEASUREMENT_SIZE: Final = _start

# Offsets as plain ints for the compiled code.
_DEV, _LOW, _UP, _TRACK = (MEASUREMENT[n].start for n in ("deviation", "bound_lower", "bound_upper", "tracking_error"))
_USAGE, _MARGIN, _S = (MEASUREMENT[n].start for n in ("bound_usage", "joint_margin", "progress"))
_EE_POS, _EE_QUAT, _TARGET_POS, _TARGET_QUAT = (
    MEASUREMENT[n].start for n in ("ee_pos", "ee_quat", "target_pos", "target_quat")
)
_O = {name: s.start for name, s in SLICES.items()}
_O_Q, _O_QD, _O_MARGIN, _O_S = _O["joint_position"], _O["joint_velocity"], _O["joint_margin"], _O["progress"]
_O_DEV, _O_LOW, _O_UP, _O_RATE = _O["deviation"], _O["bound_lower"], _O["bound_upper"], _O["bound_rate"]
_O_FREE, _O_DIR, _O_TCP, _O_QUAT = _O["free_axes"], _O["path_direction"], _O["tcp_position"], _O["target_quaternion"]
#: How far ahead the observation's bound rate looks [s].
RATE_HORIZON: Final = 1.0


@jit
def measure(
    q: FloatArray, qdot: FloatArray, control_step: int, inputs: KernelInputs
) -> tuple[NDArray[np.float32], FloatArray]:
    """Observation (62,) float32 and measurement vector (``MEASUREMENT``) at joint state ``(q, qdot)``
    [rad, rad/s] and control step ``control_step`` (``inputs``' task sampled with the lookahead
    :data:`RATE_HORIZON`)."""
    robot, task = inputs.robot, inputs.task
    free, row = task.free, row_of(task.first, task.progress.shape[0], control_step)
    values = np.zeros(MEASUREMENT_SIZE)
    deviation, lower, upper = values[_DEV : _DEV + 6], values[_LOW : _LOW + 6], values[_UP : _UP + 6]
    entry = deviation_into(q, row, inputs, deviation, lower, upper)
    is_free = np.zeros(6, dtype=np.bool_)
    for j in range(free.shape[0]):
        is_free[free[j]] = True
    obs = np.zeros(SIZE)
    usage = 0.0
    for i in range(6):
        side = upper[i] if deviation[i] >= 0.0 else -lower[i]
        normalised = deviation[i] / (max(side, BOUND_FLOOR) if is_free[i] else TRACKING_SCALE)
        obs[_O_DEV + i] = normalised
        if is_free[i]:
            usage = max(usage, abs(normalised))
        else:  # largest non-free deviation, position then rotation
            values[_TRACK + i // 3] = max(values[_TRACK + i // 3], abs(deviation[i]))
    margin = np.inf
    for i in range(7):
        low, high = robot.lower_limits[i], robot.upper_limits[i]
        joint_margin = min(max(min(q[i] - low, high - q[i]) / (0.5 * (high - low)), 0.0), 1.0)
        margin = min(margin, joint_margin)
        obs[_O_Q + i] = (q[i] - 0.5 * (low + high)) / (0.5 * (high - low))  # q / q_max for symmetric limits
        obs[_O_QD + i] = qdot[i] / robot.velocity_limits[i]
        obs[_O_MARGIN + i] = joint_margin
    s = task.progress[row]
    values[_USAGE], values[_MARGIN], values[_S] = usage, margin, s
    values[_EE_POS : _EE_POS + 3] = entry[7:10]
    quat_into(entry[10:19], values[_EE_QUAT : _EE_QUAT + 4])
    for i in range(3):
        values[_TARGET_POS + i] = task.position[row, i]
    values[_TARGET_QUAT : _TARGET_QUAT + 4] = task.quat[row]

    # Bound width change over the next RATE_HORIZON seconds, free axes only.
    later_lo, later_hi = task.later_error_lower[row], task.later_error_upper[row]
    for j in range(free.shape[0]):
        a = free[j]
        obs[_O_RATE + a] = (-later_lo[j] - -later_hi[j]) - (upper[a] - lower[a])
    remaining = task.remaining[row]
    distance = np.sqrt(remaining[0] ** 2 + remaining[1] ** 2 + remaining[2] ** 2)
    for i in range(3):
        direction = 0.0
        if distance > 1e-9:
            for c in range(3):
                direction += task.frame_t[row, i, c] * (remaining[c] / distance)
        obs[_O_DIR + i] = direction
        obs[_O_TCP + i] = entry[7 + i] / WORKSPACE_SCALE
    obs[_O_S] = s
    for i in range(6):
        obs[_O_LOW + i], obs[_O_UP + i] = lower[i], upper[i]
        obs[_O_FREE + i] = 1.0 if is_free[i] else 0.0
    obs[_O_QUAT : _O_QUAT + 4] = task.quat[row]
    result = np.empty(SIZE, dtype=np.float32)
    for i in range(SIZE):
        result[i] = np.float32(min(max(obs[i], -1.0), 1.0))
    return result, values
