"""One agent step of the kinematic plant and the measurement after it, in one compiled call.

The single env (:class:`bfr_gym.envs.plant.KinematicPlant`) and each sub-env of the native vector env
(:mod:`bfr_gym.envs.batch_kernel`) run this, so both step and measure alike. One call instead of two saves
the second unboxing of the kernel inputs and its Python around it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from bfr_gym.control.inputs import KernelInputs
from bfr_gym.control.loop import advance_kinematic
from bfr_gym.core.jit import jit
from bfr_gym.envs.measurement import measure

FloatArray = NDArray[np.float64]


@jit
def advance_measured(
    q: FloatArray, first_step: int, qdot_n: FloatArray, steps: int, tolerance: float, inputs: KernelInputs
) -> tuple[FloatArray, FloatArray, int, int, bool, bool, float, bool, NDArray[np.float32], FloatArray]:
    """:func:`bfr_gym.control.loop.advance_kinematic`'s results, then the observation (62,) float32 and the
    measurement vector (:data:`bfr_gym.envs.measurement.MEASUREMENT`) at the new state. A stopped motion (a
    joint at its limit, a bound stop) leaves the arm standing: its ``qdot_c`` is 0, as the plant sets it."""
    q_new, qdot_c, done, joint, exceeded, stop, scale_sum, limited = advance_kinematic(
        q, first_step, qdot_n, steps, tolerance, inputs
    )
    if joint != 0 or stop:
        qdot_c[:] = 0.0
    obs, values = measure(q_new, qdot_c, first_step + done, inputs)
    return q_new, qdot_c, done, joint, exceeded, stop, scale_sum, limited, obs, values
