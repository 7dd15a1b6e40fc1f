"""Render the docs' pictures of the environments (``render_mode="rgb_array"``).

Each picture shows one moment of an episode driven by the eq. (13) baseline (``agents/policies/baselines.py``): the
robot, the path (green tube, goal ball), the target (red ball), the TCP trace (yellow), the position bounds
(blue box at the target, blue lines along the path) and the rotation bounds (magenta sectors at the TCP,
the tool's direction as a white ray); see ``bfr_gym/envs/overlay.py``.

* ``render_line_tracking.png``: LineTracking with ``free_axes="full"`` (the paper's Fig. 3 case: x, z,
  rx, ry, rz free) when the target is at ``--progress`` of the line;
* ``render_random_line.png``: the RandomLine task drawn by ``--seed`` at ``--progress`` of its line;
* ``robots.png``: the shipped robots (``bfr_gym.robot.catalog``) side by side in one pose each;
* ``robot_paths.png``: each shipped robot on RandomPath, at ``--progress`` of the first arc or spline task
  (seeds 0, 1, ...) with free axes that the eq. (13) baseline finishes inside its bounds;
* ``obstacle_line.png``: ObstacleLine, the first validation task (seeds 5,000,000, ...) that eq. (13) ends on an
  obstacle and the hand-coded repulsion (``agents/policies/obstacle_avoidance.py``) finishes: eq. (13) at its collision,
  the repulsion at the same step (obstacles purple, the clearance an orange or red line).

The PNGs are reduced to 256 colours, which keeps a 480 x 640 frame near 35 kB.

    .venv/bin/python scripts/render_frames.py --out docs
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from PIL import Image, ImageDraw

import bfr_gym
from agents.evaluation.rollouts import run_episode
from agents.policies.baselines import JointLimitAvoidancePolicy
from bfr_gym.curves import ArcPath, SplinePath
from bfr_gym.robot.catalog import ROBOT_NAMES, robot_mjcf


def env_id(name: str) -> str:
    """The registered id whose name contains ``name`` (the version suffix may change)."""
    return next(i for i in bfr_gym.ENV_IDS if name in i)


def frame_at(make_id: str, progress: float, seed: int, size: tuple[int, int], **kwargs: Any) -> NDArray[np.uint8]:
    """The frame (height, width, 3) uint8 once the target has passed ``progress`` of the path (or the
    episode has ended), running the eq. (13) baseline from ``reset(seed=seed)``."""
    env = gym.make(make_id, render_mode="rgb_array", render_size=size, **kwargs)
    policy = JointLimitAvoidancePolicy.for_env(env)
    obs, info = env.reset(seed=seed)
    done = False
    while info.get("progress", 0.0) < progress and not done:
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        done = terminated or truncated
    frame = env.render()
    env.close()
    assert isinstance(frame, np.ndarray)
    return frame


#: A pose per shipped robot for ``robots.png`` [rad]: elbow bent, tool pointing down and forward.
ROBOT_POSES = {
    "lwr4plus": (0.0, -0.6, 0.0, 1.4, 0.0, -0.9, 0.0),
    "iiwa14": (0.0, -0.6, 0.0, 1.4, 0.0, -0.9, 0.0),
    "panda": (0.0, 0.3, 0.0, -2.0, 0.0, 2.2, 0.8),
}


def robots_frame(size: tuple[int, int]) -> NDArray[np.uint8]:
    """The shipped robots in their :data:`ROBOT_POSES`, one panel each (height, width, 3) uint8."""
    import mujoco  # after bfr_gym, which chooses the headless backend

    panels = []
    for name, pose in ROBOT_POSES.items():
        model = mujoco.MjModel.from_xml_string(robot_mjcf(name))
        data = mujoco.MjData(model)
        data.qpos[:] = pose
        mujoco.mj_forward(model, data)
        camera = mujoco.MjvCamera()
        camera.lookat[:], camera.distance, camera.azimuth, camera.elevation = (0.3, 0.0, 0.5), 2.2, 90.0, -8.0
        with mujoco.Renderer(model, size[0], size[1] // len(ROBOT_POSES)) as renderer:
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
            renderer.update_scene(data, camera)
            panels.append(renderer.render())
    return np.concatenate(panels, axis=1)


def is_curved(path: object) -> bool:
    return isinstance(path, ArcPath) or (isinstance(path, SplinePath) and len(path.points) > 2)


def first_curved_success(robot: str, max_seed: int = 40) -> int:
    """The first RandomPath seed whose task is an arc or a spline with free axes that eq. (13) finishes."""
    env = gym.make(env_id("RandomPath"), robot=robot)
    policy = JointLimitAvoidancePolicy.for_env(env)
    for seed in range(max_seed):
        env.reset(seed=seed)
        task = env.unwrapped.task  # type: ignore[attr-defined]
        if is_curved(task.timing.path) and task.region.k and run_episode(env, policy, seed).success:
            return seed
    raise RuntimeError(f"no curved task that eq. 13 finishes on {robot} in seeds 0-{max_seed - 1}")


def robot_paths_frame(progress: float, size: tuple[int, int]) -> NDArray[np.uint8]:
    """One panel per shipped robot on its :func:`first_curved_success` task, captioned."""
    panels = []
    for robot in ROBOT_NAMES:
        seed = first_curved_success(robot)
        frame = frame_at(env_id("RandomPath"), progress, seed, size, robot=robot)
        image = Image.fromarray(frame)
        ImageDraw.Draw(image).text((8, 8), f"{robot}, RandomPath seed {seed}", fill=(255, 255, 255))
        panels.append(np.asarray(image))
    return np.concatenate(panels, axis=1)


def _frames(make_id: str, policy: Any, seed: int, size: tuple[int, int]) -> tuple[list[NDArray[np.uint8]], bool]:
    """Every step's frame of the episode from ``reset(seed=seed)`` of the policy ``policy(env)`` makes, and whether
    it succeeded."""
    env = gym.make(make_id, render_mode="rgb_array", render_size=size)
    acting = policy(env)
    obs, info = env.reset(seed=seed)
    frames: list[NDArray[np.uint8]] = []
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(acting.predict(obs)[0])
        frame = env.render()
        assert isinstance(frame, np.ndarray)
        frames.append(frame)
        done = terminated or truncated
    env.close()
    return frames, bool(info["is_success"])


def obstacle_frame(size: tuple[int, int], first_seed: int = 5_000_000, tries: int = 40) -> NDArray[np.uint8]:
    """Eq. (13) at its collision beside the repulsion policy at the same step, on the first validation task where
    eq. (13) collides and the repulsion succeeds, captioned."""
    from agents.policies.obstacle_avoidance import ObstacleRepulsionPolicy

    make_id = env_id("ObstacleLine")
    for seed in range(first_seed, first_seed + tries):
        baseline, baseline_ok = _frames(make_id, JointLimitAvoidancePolicy.for_env, seed, size)
        if baseline_ok:
            continue
        avoiding, avoiding_ok = _frames(make_id, ObstacleRepulsionPolicy, seed, size)
        if not avoiding_ok or len(avoiding) < len(baseline):
            continue
        panels = []
        for frame, caption in ((baseline[-1], "eq. 13: hits the obstacle"), (avoiding[len(baseline) - 1],
                               "repulsion (hand-coded): swings the arm past it")):  # fmt: skip
            image = Image.fromarray(frame)
            ImageDraw.Draw(image).text((8, 8), f"ObstacleLine seed {seed}, step {len(baseline)}: {caption}")
            panels.append(np.asarray(image))
        return np.concatenate(panels, axis=1)
    raise RuntimeError(f"no task in seeds {first_seed}-{first_seed + tries - 1} that eq. 13 hits and repulsion passes")


def save_png(frame: NDArray[np.uint8], path: Path) -> int:
    """Write ``frame`` as a 256-colour PNG; returns its size [bytes]."""
    image = Image.fromarray(frame).quantize(colors=256, method=Image.Quantize.MEDIANCUT)
    image.save(path, optimize=True)
    return path.stat().st_size


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("docs"), help="folder for the PNGs (default: docs)")
    parser.add_argument("--height", type=int, default=480, help="frame height [pixels] (default: 480)")
    parser.add_argument("--width", type=int, default=640, help="frame width [pixels] (default: 640)")
    parser.add_argument("--progress", type=float, default=0.5, help="share of the path done (default: 0.5)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the RandomLine task (default: 1)")
    args = parser.parse_args(argv)

    args.out.mkdir(parents=True, exist_ok=True)
    size = (args.height, args.width)
    frames = {
        "render_line_tracking.png": frame_at(env_id("LineTracking"), args.progress, 0, size, free_axes="full"),
        "render_random_line.png": frame_at(env_id("RandomLine"), args.progress, args.seed, size),
        "robots.png": robots_frame((size[0], size[1] * 2)),
        "robot_paths.png": robot_paths_frame(max(args.progress, 0.7), (size[0] * 3 // 4, size[1] * 3 // 4)),
        "obstacle_line.png": obstacle_frame(size),
    }
    for name, frame in frames.items():
        print(f"{args.out / name}: {save_png(frame, args.out / name) / 1000:.0f} kB")


if __name__ == "__main__":
    main()
