"""bfr-gym: learning null-space policies for robots with bounded functional redundancy.

Importing this package registers the Gymnasium environments listed in :data:`ENV_IDS`; it imports
neither torch nor rerun (nor MuJoCo: environments load lazily on ``gymnasium.make``).
"""

import os

# Headless rendering where no display is named. It must precede the first `import mujoco` of any module,
# and every submodule import runs this file first.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

import gymnasium

from bfr_gym.errors import BfrGymError, ConfigurationError, InputError

__version__ = "0.1.0"

_REGISTRATIONS = (  # id, module:class in bfr_gym.envs, max_episode_steps (at the default 25 Hz)
    ("bfr_gym/LineTracking-v1", "line_tracking:LineTrackingEnv", 250),
    ("bfr_gym/RandomLine-v2", "random_line:RandomLineEnv", 300),
    ("bfr_gym/RandomPath-v0", "random_path:RandomPathEnv", 450),
    ("bfr_gym/ObstacleLine-v0", "obstacle_line:ObstacleLineEnv", 300),
)
#: Ids without a native vector env (``gymnasium.make_vec`` steps their single envs).
_NO_NATIVE_VECTOR = ("bfr_gym/ObstacleLine-v0",)
for _id, _entry_point, _max_steps in _REGISTRATIONS:
    gymnasium.register(
        id=_id,
        entry_point=f"bfr_gym.envs.{_entry_point}",
        vector_entry_point=None
        if _id in _NO_NATIVE_VECTOR
        else f"bfr_gym.envs.vector:{_entry_point.split(':')[0]}",  # the native vector env
        max_episode_steps=_max_steps,
    )

#: Registered environment ids, read back from Gymnasium's registry.
ENV_IDS = tuple(env_id for env_id in gymnasium.registry if env_id.startswith("bfr_gym/"))
#: The ids with a native vector env (``gymnasium.make_vec(id, n, vectorization_mode="vector_entry_point")``).
NATIVE_VECTOR_IDS = tuple(env_id for env_id in ENV_IDS if gymnasium.spec(env_id).vector_entry_point is not None)

__all__ = ["ENV_IDS", "NATIVE_VECTOR_IDS", "BfrGymError", "ConfigurationError", "InputError", "__version__"]
