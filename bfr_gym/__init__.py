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

#: Registered environment ids.
ENV_IDS = ("bfr_gym/LineTracking-v1", "bfr_gym/RandomLine-v1")

gymnasium.register(
    id="bfr_gym/LineTracking-v1",
    entry_point="bfr_gym.envs.line_tracking:LineTrackingEnv",
    vector_entry_point="bfr_gym.envs.vector:line_tracking",
    max_episode_steps=250,
)
gymnasium.register(
    id="bfr_gym/RandomLine-v1",
    entry_point="bfr_gym.envs.random_line:RandomLineEnv",
    vector_entry_point="bfr_gym.envs.vector:random_line",
    max_episode_steps=300,
)

__all__ = ["ENV_IDS", "BfrGymError", "ConfigurationError", "InputError", "__version__"]
