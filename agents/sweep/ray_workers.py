"""What every Ray worker process runs first (``runtime_env={"worker_process_setup_hook": SETUP_HOOK}``), for
scripts/sweep.py and scripts/rllib_ppo.py: registering the env ids, so ``gymnasium.make("bfr_gym/...")`` works in
the worker as it does in the driver. This module imports neither Ray nor torch.
"""

from __future__ import annotations

from typing import Final

#: The hook's import path, as Ray's runtime environment takes it.
SETUP_HOOK: Final = "agents.sweep.ray_workers.register_envs"


def register_envs() -> None:
    """Register the bfr_gym ids in this process (they are registered on import)."""
    import bfr_gym  # noqa: F401
