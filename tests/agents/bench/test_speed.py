"""agents/bench/speed.py and parallel.py: a step's parts and the stand-in env behind bench.py's ceilings."""

import numpy as np
from gymnasium.utils.env_checker import check_env

from agents.bench import parallel, speed


def test_step_parts_count_the_compiled_call_inside_the_step():
    parts, sample_us = speed.step_parts(["bfr_gym/LineTracking-v2", speed.PUSHER_ID], 0.05, rounds=1)
    ours, pusher = parts["bfr_gym/LineTracking-v2"], parts[speed.PUSHER_ID]
    assert 0 < ours["compiled_us"] < ours["step_us"]
    assert "compiled_us" not in pusher and pusher["step_us"] > 0 and sample_us > 0


def test_stand_in_env_is_a_valid_env_with_random_lines_shapes_and_episode_length():
    env = parallel.StandInEnv(1e-6)
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs.shape == (62,) and info == {}
    truncations = [env.step(np.zeros(7, np.float32))[3] for _ in range(90)]
    assert truncations == [False] * 89 + [True]
