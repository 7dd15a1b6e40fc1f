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

_REGISTRATIONS = (  # id, module:class in bfr_gym.envs, its native vector env's module:function, max_episode_steps
    ("bfr_gym/LineTracking-v2", "line_tracking:LineTrackingEnv", "vector:line_tracking", 250),
    ("bfr_gym/RandomLine-v3", "random_line:RandomLineEnv", "vector:random_line", 300),
    ("bfr_gym/RandomPath-v2", "random_path:RandomPathEnv", "vector:random_path", 450),
    ("bfr_gym/ObstacleLine-v3", "obstacle_line:ObstacleLineEnv", "obstacle_vector:obstacle_line", 300),
)
for _id, _entry_point, _vector_entry_point, _max_steps in _REGISTRATIONS:
    gymnasium.register(
        id=_id,
        entry_point=f"bfr_gym.envs.{_entry_point}",
        vector_entry_point=f"bfr_gym.envs.{_vector_entry_point}",  # the native vector env
        max_episode_steps=_max_steps,
    )

#: Registered environment ids, read back from Gymnasium's registry.
ENV_IDS = tuple(env_id for env_id in gymnasium.registry if env_id.startswith("bfr_gym/"))
#: The ids with a native vector env (``gymnasium.make_vec(id, n, vectorization_mode="vector_entry_point")``).
NATIVE_VECTOR_IDS = tuple(env_id for env_id in ENV_IDS if gymnasium.spec(env_id).vector_entry_point is not None)

__all__ = ["ENV_IDS", "NATIVE_VECTOR_IDS", "BfrGymError", "ConfigurationError", "InputError", "__version__"]
