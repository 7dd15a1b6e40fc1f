"""The render modes: ``"rgb_array"`` frames from an offscreen :class:`mujoco.Renderer`, ``"human"``
through MuJoCo's passive viewer window (an env instance lists it only where a display is named,
:func:`render_modes`); both draw :mod:`bfr_gym.envs.overlay` over the robot."""

from __future__ import annotations

import os
import sys
import time
import warnings
from collections.abc import Sequence
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from bfr_gym.envs.overlay import Shape, add_shapes, framing
from bfr_gym.envs.task import Task
from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.mjcf import OFFSCREEN_SIZE


class View(Protocol):
    """Where the pictures go: a frame per call (``rgb_array``) or a window (``human``)."""

    def show(self, data: mujoco.MjData, task: Task | None, shapes: Sequence[Shape]) -> NDArray[np.uint8] | None:
        """Draw the robot in state ``data`` with ``shapes``, the camera framing ``task``."""
        ...

    def close(self) -> None:
        """Release the renderer or the window; a second call does nothing."""
        ...


class OffscreenView:
    """Frames of ``size`` (height, width) [pixels] from an offscreen renderer."""

    def __init__(self, model: mujoco.MjModel, size: tuple[int, int]) -> None:
        self._renderer: mujoco.Renderer | None = mujoco.Renderer(model, *size)
        # The floor's mirror image of the decorations would only clutter the frame.
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self._camera = mujoco.MjvCamera()
        self._framed: Task | None = None
        framing(None).apply(self._camera)

    def show(self, data: mujoco.MjData, task: Task | None, shapes: Sequence[Shape]) -> NDArray[np.uint8]:
        """The frame, (height, width, 3) uint8."""
        if self._renderer is None:
            raise RuntimeError("render() after close()")
        if task is not self._framed:
            framing(task).apply(self._camera)
            self._framed = task
        self._renderer.update_scene(data, self._camera)
        add_shapes(self._renderer.scene, shapes)
        image: NDArray[np.uint8] = self._renderer.render()
        return image

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class WindowView:
    """MuJoCo's passive viewer on ``data``, redrawn at most ``fps`` times per second: :meth:`show` waits for
    the next frame's time, so that an episode plays at the agent's rate. The camera frames each new task
    (mouse moves last until then); once the user closes the window, :meth:`show` does nothing."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, fps: float) -> None:
        from mujoco import viewer  # loads GLFW, which only this mode needs

        self._handle = viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False)
        self._period = 1.0 / fps
        self._next = 0.0
        self._framed: Task | None = None
        self._aimed = False

    def show(self, data: mujoco.MjData, task: Task | None, shapes: Sequence[Shape]) -> None:
        handle = self._handle
        if not handle.is_running():
            return
        delay = self._next - time.monotonic()
        if delay > 0.0:
            time.sleep(delay)
        with handle.lock():
            if not self._aimed or task is not self._framed:
                framing(task).apply(handle.cam)
                self._framed, self._aimed = task, True
            scene = handle.user_scn
            scene.ngeom = 0
            add_shapes(scene, shapes)
        handle.sync()
        self._next = time.monotonic() + self._period

    def close(self) -> None:
        self._handle.close()  # asks the viewer's thread to end; waits for nothing


def open_view(render_mode: str, model: mujoco.MjModel, data: mujoco.MjData, size: tuple[int, int], fps: float) -> View:
    """The view for ``render_mode`` (``"rgb_array"`` or ``"human"``) of ``size`` (height, width) [pixels]
    at most ``fps`` [1/s] (human)."""
    if render_mode == "human":
        return WindowView(model, data, fps)
    return OffscreenView(model, size)


def display_problem(probe: bool = True) -> str | None:
    """Why no window can open here, or None when one can: a display is named and (with ``probe``) GLFW
    reaches it."""
    display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    if sys.platform.startswith(("linux", "freebsd")) and not display:
        return "neither DISPLAY nor WAYLAND_DISPLAY is set (no display)"
    if not probe:
        return None
    import glfw

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # GLFW warns on failure; the caller's error says it
        if not glfw.init():
            return f"GLFW cannot open the display {display!r}"
    return None


def render_modes() -> list[str]:
    """The render modes that work here: ``"human"`` only where a display is named. The env classes declare
    both, so that ``gymnasium.make(..., render_mode="human")`` reaches :func:`check_render_mode`'s clear
    error instead of Gymnasium's pygame fallback; their instances declare these, since Gymnasium's checker
    makes every mode an instance declares."""
    return ["rgb_array"] if display_problem(probe=False) else ["human", "rgb_array"]


def check_render_mode(render_mode: str | None, accepted: Sequence[str]) -> None:
    """Raise unless ``render_mode`` is None or in ``accepted`` and, for ``"human"``, a display exists.

    Raises:
        ConfigurationError: for ``"human"`` without a display, or a mode not in ``accepted``.
    """
    if render_mode == "human" and (problem := display_problem()) is not None:
        raise ConfigurationError(
            f"render_mode='human' opens MuJoCo's viewer window, but {problem}. Use render_mode='rgb_array' "
            "for frames as (height, width, 3) uint8 arrays (e.g. with gymnasium.wrappers.RecordVideo), or "
            "run with a display (e.g. under xvfb-run)."
        )
    if render_mode not in (None, *accepted):
        raise ConfigurationError(f"unknown render_mode {render_mode!r}; accepted are None or {list(accepted)}")


def check_render_size(render_size: object) -> tuple[int, int]:
    """``render_size`` as ``(height, width)`` [pixels] when it is a pair of positive ints no larger than the
    model's offscreen buffer, :data:`bfr_gym.robot.mjcf.OFFSCREEN_SIZE`.

    Raises:
        ConfigurationError: for anything else.
    """
    pair = tuple(render_size) if isinstance(render_size, (tuple, list)) else ()
    if not (
        len(pair) == 2
        and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in pair)
        and all(0 < v <= limit for v, limit in zip(pair, OFFSCREEN_SIZE, strict=True))
    ):
        raise ConfigurationError(
            f"render_size must be a pair of positive ints (height, width) [pixels] of at most {OFFSCREEN_SIZE}, "
            f"got {render_size!r}"
        )
    return int(pair[0]), int(pair[1])
