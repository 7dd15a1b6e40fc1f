"""Rendering: frame shape, what the overlay draws (and that it shows), the camera, argument checks, human mode.

No torch import here: tests/envs/test_envs.py imports torch._dynamo before any renderer exists (a first
import after an EGL context segfaults), and pytest imports every test module before running one.
"""

import math
import os
import sys
import time

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import bfr_gym
from bfr_gym.envs import overlay, rendering
from bfr_gym.errors import ConfigurationError

LINE_TRACKING = next(i for i in bfr_gym.ENV_IDS if "LineTracking" in i)
RANDOM_LINE = next(i for i in bfr_gym.ENV_IDS if "RandomLine" in i)
SIZE = (120, 160)


def make(env_id=LINE_TRACKING, render_mode="rgb_array", **kwargs):
    return gym.make(env_id, render_mode=render_mode, render_size=kwargs.pop("render_size", SIZE), **kwargs)


def frames(env):
    """The frame with the overlay and the same frame without it."""
    image = env.render()
    base = env.unwrapped
    return image, base._renderer.show(base.data, base.task, [])


def colour_share(image, rgb):
    """Share of pixels within 60 (per channel) of ``rgb`` (0-255)."""
    return float((np.abs(image.astype(int) - np.array(rgb)).max(axis=-1) < 60).mean())


@pytest.mark.parametrize("env_id", bfr_gym.ENV_IDS)
def test_frames_have_the_render_size_and_the_overlay_changes_them(env_id):
    env = make(env_id, render_size=(96, 128))
    env.reset(seed=1)
    image, bare = frames(env)
    assert image.shape == (96, 128, 3) and image.dtype == np.uint8
    assert (np.abs(image.astype(int) - bare).max(axis=-1) > 40).mean() > 0.005  # overlay on > 0.5 %
    env.close()
    env.close()  # a second close does nothing


def test_path_bounds_and_sectors_show_in_their_colours():
    """LineTracking 'full' at the start: the path (green), the position slab (blue) and the rotation
    sectors (magenta) all appear in the frame, and only with the overlay."""
    env = make(free_axes="full", render_size=(240, 320))
    env.reset()
    image, bare = frames(env)
    for rgba in (overlay.PATH_RGBA, overlay.POSITION_EDGE_RGBA, overlay.ROTATION_EDGE_RGBA):
        rgb = [255 * c for c in rgba[:3]]
        assert colour_share(image, rgb) > 1e-3 > colour_share(bare, rgb), rgba
    env.close()


def test_position_box_and_rotation_sectors_match_the_bounds():
    env = make(free_axes="full")
    env.reset()
    task, data, site = env.unwrapped.task, env.unwrapped.data, env.unwrapped._site
    start = task.timing.path.position(0.0)
    fill, *_ = overlay.position_bound_shapes(task, 0.0, 0.0)
    # The paper's caps x 0.1 m, z 0.05 m (y is not free: thin) about P1, world axes.
    np.testing.assert_allclose(fill.size, [0.1, overlay.THIN, 0.05])
    np.testing.assert_allclose(fill.pos, start)

    tcp, rotation = data.site_xpos[site], data.site_xmat[site].reshape(3, 3)
    sectors = overlay.rotation_bound_shapes(task, 0.0, 0.0, tcp, rotation)
    triangles = [s for s in sectors if s.kind == mujoco.mjtGeom.mjGEOM_TRIANGLE]
    angles = [math.atan2(np.linalg.norm(np.cross(*t.mat.T[:2])), t.mat[:, 0] @ t.mat[:, 1]) for t in triangles]
    assert sum(angles) == pytest.approx(2 * (0.2 + 0.4 + 0.6))  # rx, ry, rz sectors: their full ranges
    env.close()


def test_no_overlay_before_reset_and_no_frame_without_a_render_mode():
    env = make()
    assert env.unwrapped._draw_path() == []
    assert env.unwrapped.render().shape == (*SIZE, 3)  # the arm alone (the wrappers insist on reset first)
    env.close()
    assert gym.make(LINE_TRACKING).unwrapped.render() is None


def project(points, pose, fovy, aspect):
    """Normalised image coordinates (n, 2), in [-1, 1] inside the frame, of world points (n, 3) [m]."""
    az, el = math.radians(pose.azimuth), math.radians(pose.elevation)
    forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
    v = np.asarray(points) - (pose.lookat - pose.distance * forward)
    depth, half = v @ forward, math.tan(math.radians(fovy) / 2)
    return np.column_stack([(v @ np.cross(forward, up)) / (depth * half * aspect), (v @ up) / (depth * half)])


def test_camera_frames_the_path_and_the_arm():
    for env_id, seeds in ((LINE_TRACKING, [0]), (RANDOM_LINE, range(12))):
        env = gym.make(env_id)
        base = env.unwrapped
        for seed in seeds:
            env.reset(seed=seed)
            path = base.task.timing.path
            points = np.vstack([path.position(0.0), path.position(1.0), base.data.xpos[1:]])
            corners = project(points, overlay.framing(base.task), base.model.vis.global_.fovy, 640 / 480)
            assert np.abs(corners).max() < 0.95, (env_id, seed)
        env.close()


@pytest.mark.parametrize("size", [(0, 0), (480,), (480, -640), (480.0, 640), (True, 640), "480x640", (961, 640), None])
def test_bad_render_size_is_refused(size):
    with pytest.raises(ConfigurationError, match=r"render_size must be a pair of positive ints \(height, width\)"):
        gym.make(LINE_TRACKING, render_size=size)


def test_render_size_accepts_a_list_and_numpy_ints():
    assert rendering.check_render_size([np.int64(96), 128]) == (96, 128)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the display check reads DISPLAY on Linux")
def test_human_mode_without_a_display_fails_at_make_with_the_way_out(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert rendering.render_modes() == ["rgb_array"]  # what Gymnasium's checker then makes
    with pytest.raises(ConfigurationError, match=r"render_mode='human'.*no display.*render_mode='rgb_array'"):
        gym.make(LINE_TRACKING, render_mode="human")


@pytest.mark.skipif(
    not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or rendering.display_problem() is not None,
    reason="needs a display (e.g. xvfb-run)",
)
def test_human_mode_draws_the_overlay_in_reset_and_step_and_closes():
    env = gym.make(LINE_TRACKING, render_mode="human", free_axes="full")
    env.reset()
    start = time.monotonic()
    for _ in range(3):
        env.step(np.zeros(7, dtype=np.float32))
    assert time.monotonic() - start >= 2.5 / env.metadata["render_fps"]  # paced at most at render_fps
    handle = env.unwrapped._renderer._handle
    assert handle.is_running() and handle.user_scn.ngeom > 100
    assert env.render() is None
    start = time.monotonic()
    env.close()
    assert time.monotonic() - start < 1.0 and not handle.is_running()
