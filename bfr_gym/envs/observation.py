"""The observation vector: every entry scaled into [-1, 1] (joint margins and flags into [0, 1]).

| slice | size | entry | scaling |
|---|---|---|---|
| ``joint_position`` | 7 | ``q`` | ``(q - q_mid) / q_half_range`` (``q / q_max`` for symmetric limits) |
| ``joint_velocity`` | 7 | measured ``qdot`` | ``qdot / qdot_max``, clipped |
| ``joint_margin`` | 7 | distance to the nearer limit | 1 at mid-range, 0 at the limit |
| ``progress`` | 1 | path parameter ``s`` | as is, in [0, 1] |
| ``deviation`` | 6 | deviation in the task frame | free axes: / bound on that side; others: / ``TRACKING_SCALE`` |
| ``bound_lower`` | 6 | lower deviation bounds [m, rad] | clipped to [-1, 0]; 0 for non-free axes |
| ``bound_upper`` | 6 | upper deviation bounds [m, rad] | clipped to [0, 1]; 0 for non-free axes |
| ``bound_rate`` | 6 | change of the bound width over the next second [m, rad] | clipped to [-1, 1] |
| ``free_axes`` | 6 | 1 where the axis is free | {0, 1} |
| ``path_direction`` | 3 | unit direction of the remaining path, task frame | as is |
| ``tcp_position`` | 3 | TCP position in the world | ``/ WORKSPACE_SCALE``, clipped |
| ``target_quaternion`` | 4 | ``Q_d`` (w, x, y, z) | as is |
"""

from __future__ import annotations

from typing import Final

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Deviation in a non-free direction that maps to 1 [m or rad].
TRACKING_SCALE: Final = 0.01
#: TCP distance from the base that maps to 1 [m].
WORKSPACE_SCALE: Final = 1.5
#: Floor of the bound in the normalisation of a deviation [m, rad]: the controller's tolerance.
BOUND_FLOOR: Final = 1e-5

FIELDS: Final[tuple[tuple[str, int], ...]] = (
    ("joint_position", 7),
    ("joint_velocity", 7),
    ("joint_margin", 7),
    ("progress", 1),
    ("deviation", 6),
    ("bound_lower", 6),
    ("bound_upper", 6),
    ("bound_rate", 6),
    ("free_axes", 6),
    ("path_direction", 3),
    ("tcp_position", 3),
    ("target_quaternion", 4),
)
SIZE: Final = sum(size for _, size in FIELDS)
#: Where each field sits in the vector.
SLICES: Final[dict[str, slice]] = {}
_start = 0
for _name, _size in FIELDS:
    SLICES[_name] = slice(_start, _start + _size)
    _start += _size


def observation_space() -> spaces.Box:
    """The Box all observations lie in: [-1, 1] for every entry, float32."""
    return spaces.Box(-1.0, 1.0, shape=(SIZE,), dtype=np.float32)


def joint_margins(q: FloatArray, lower: FloatArray, upper: FloatArray) -> FloatArray:
    """Normalised distance of each joint to its nearer limit: 1 at mid-range, 0 at the limit, (7,)."""
    half_range = 0.5 * (upper - lower)
    result: FloatArray = np.clip(np.minimum(q - lower, upper - q) / half_range, 0.0, 1.0)
    return result


def joint_positions(observation: NDArray[np.floating], lower: FloatArray, upper: FloatArray) -> FloatArray:
    """``q`` [rad] (..., 7) back from observations (..., SIZE): the inverse of the ``joint_position`` scaling."""
    obs = np.asarray(observation, dtype=np.float64)[..., SLICES["joint_position"]]
    result: FloatArray = 0.5 * (lower + upper) + obs * (0.5 * (upper - lower))
    return result


def normalised_deviation(
    deviation: FloatArray, lower: FloatArray, upper: FloatArray, free: NDArray[np.bool_]
) -> FloatArray:
    """Deviation divided by the bound on its side (free axes) or by ``TRACKING_SCALE`` (others), (6,).

    Not clipped: for a free axis, a magnitude above 1 means the bound is exceeded.
    """
    side = np.where(deviation >= 0.0, upper, -lower)
    scale = np.where(free, np.maximum(side, BOUND_FLOOR), TRACKING_SCALE)
    result: FloatArray = deviation / scale
    return result


def build(values: dict[str, FloatArray]) -> NDArray[np.float32]:
    """Assemble the observation from its fields (already scaled), clipping into the Box."""
    vector = np.concatenate([np.asarray(values[name], dtype=np.float64).reshape(size) for name, size in FIELDS])
    result: NDArray[np.float32] = np.clip(vector, -1.0, 1.0).astype(np.float32)
    return result
