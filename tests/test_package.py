"""Package-level promises: light import, typed, documented environments."""

import subprocess
import sys
from pathlib import Path

import pytest

from bfr_gym.envs.line_tracking import LineTrackingEnv
from bfr_gym.envs.random_line import RandomLineEnv

SECTIONS = (
    "Description",
    "Action Space",
    "Observation Space",
    "Rewards",
    "Starting State",
    "Episode End",
    "Arguments",
    "Version History",
)


def test_importing_bfr_gym_loads_neither_torch_nor_rerun_nor_mujoco_nor_ray():
    code = "import sys, bfr_gym; print(sorted(m for m in ('torch', 'rerun', 'mujoco', 'ray') if m in sys.modules))"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"


def test_package_ships_type_information():
    import bfr_gym

    assert Path(bfr_gym.__file__).with_name("py.typed").exists()


@pytest.mark.parametrize("env_class", [LineTrackingEnv, RandomLineEnv])
def test_env_docstrings_have_gymnasium_sections(env_class):
    doc = env_class.__doc__ or ""
    for section in SECTIONS:
        assert f"## {section}" in doc, section


def test_the_ray_worker_hook_registers_the_ids_without_ray_or_torch():
    code = (
        "import sys, gymnasium; from agents.sweep.ray_workers import register_envs; register_envs(); "
        "print('bfr_gym/RandomLine-v3' in gymnasium.registry, sorted(m for m in ('torch', 'ray') if m in sys.modules))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "True []"
