"""Gymnasium environments; registered by ``import bfr_gym`` and built with ``gymnasium.make``."""

import os

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"  # headless rendering; must precede the first `import mujoco` of any module here
