"""Shared machinery of the bfr_gym environments: the agent's action is the null-space velocity ``qdot_n``.

Data path per agent step: action -> ``qdot_n`` -> controller (eqs. 5-12, at ``control_rate``) ->
``qdot_c`` -> plant -> observation. The controller's saturation keeps every free-direction deviation
inside its bounds whatever the action, so exploration is safe for the path constraints by construction.
"""

from __future__ import annotations

import itertools
import math
import os
from dataclasses import dataclass
from typing import Any, cast

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"  # headless rendering; must precede the first `import mujoco`

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from bfr_gym.control.controller import BoundedRedundancyController
from bfr_gym.envs import fast_observation, observation
from bfr_gym.envs.plant import PLANT_NAMES, make_plant
from bfr_gym.envs.task import Task
from bfr_gym.errors import ConfigurationError, InputError
from bfr_gym.robot.kinematics import Kinematics
from bfr_gym.robot.lwr4 import DEFAULT_TOOL_LENGTH
from bfr_gym.robot.mjcf import TIMESTEP, lwr4_mjcf

FloatArray = NDArray[np.float64]

#: Largest amount a free-direction deviation may exceed its bound before a step costs 1 [m, rad].
BOUND_TOLERANCE = 1e-5
#: Pose error at the end of the path within which the episode succeeds [m], [rad].
GOAL_POSITION_TOLERANCE = 1e-3
GOAL_ORIENTATION_TOLERANCE = 1e-2
#: Time after the path's end allowed for reaching the goal tolerance [s].
SETTLE_TIME = 0.5


@dataclass(frozen=True)
class RewardWeights:
    """Reward per agent step ``r = dt_a (margin * joint_margin - deviation * bound_usage
    - action * mean(a^2))``, plus ``success`` at a successful end or ``failure`` (negative) at a joint
    limit, a collision, or a missed goal. ``dt_a`` is the agent period [s]."""

    success: float = 10.0
    failure: float = -10.0
    margin: float = 1.0
    deviation: float = 0.1
    action: float = 0.05


class BoundedRedundancyEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """Base class: subclasses provide :meth:`_make_task`. See :class:`LineTrackingEnv` for the docs."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}  # noqa: RUF012 (Gymnasium's convention)

    def __init__(
        self,
        *,
        tool_length: float = DEFAULT_TOOL_LENGTH,
        kp: float = 100.0,
        self_motion_limit: float = 1.0,
        null_space_speed: float | None = None,
        plant: str = "kinematic",
        control_rate: float = 500.0,
        action_rate: float = 25.0,
        reward_weights: RewardWeights | None = None,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (480, 640),
        controller_implementation: str = "auto",
    ) -> None:
        if plant not in PLANT_NAMES:
            raise ConfigurationError(f"unknown plant {plant!r}; accepted are {PLANT_NAMES}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ConfigurationError(
                f"unknown render_mode {render_mode!r}; accepted are None or {self.metadata['render_modes']}"
            )
        if not (np.isfinite(control_rate) and control_rate >= 500.0):
            raise ConfigurationError(f"control_rate must be >= 500 Hz, got {control_rate!r}")
        substeps = control_rate / action_rate if action_rate > 0 else 0.0
        if not (np.isfinite(substeps) and substeps >= 1 and abs(substeps - round(substeps)) < 1e-9):
            raise ConfigurationError(
                f"action_rate must divide control_rate ({control_rate} Hz) into a whole number of steps, "
                f"got {action_rate!r}"
            )
        self.control_dt = 1.0 / control_rate
        if plant == "dynamic" and abs(self.control_dt / TIMESTEP - round(self.control_dt / TIMESTEP)) > 1e-9:
            raise ConfigurationError(f"the dynamic plant needs control_rate dividing {1 / TIMESTEP:.0f} Hz")
        self.control_steps_per_action = round(substeps)
        self.agent_dt = self.control_dt * self.control_steps_per_action
        self.kp, self.self_motion_limit = kp, self_motion_limit
        self.controller_implementation = controller_implementation
        self.reward_weights = reward_weights or RewardWeights()
        self.render_mode = render_mode
        self._render_size = render_size
        self.metadata = {**self.metadata, "render_fps": round(action_rate)}

        self.kinematics = Kinematics(tool_length)
        self.model = mujoco.MjModel.from_xml_string(lwr4_mjcf(tool_length))
        self.data = mujoco.MjData(self.model)
        self.plant = make_plant(plant, self.model, self.data)
        self.lower_limits, self.upper_limits = self.kinematics.position_limits()
        self.velocity_limits = self.kinematics.velocity_limits()
        speed = self.velocity_limits if null_space_speed is None else np.broadcast_to(null_space_speed, (7,))
        if not np.all(np.isfinite(speed)) or np.any(np.asarray(speed) <= 0.0):
            raise ConfigurationError(f"null_space_speed must be > 0 [rad/s], got {null_space_speed!r}")
        #: ``qdot_n = action * null_space_speed`` [rad/s], (7,).
        self.null_space_speed = np.array(speed, dtype=float)

        self.action_space = cast(spaces.Space[NDArray[np.float32]], spaces.Box(-1.0, 1.0, (7,), np.float32))
        self.observation_space = cast(spaces.Space[NDArray[np.float32]], observation.observation_space())
        self._site = self.model.site("tcp").id
        self._renderer: mujoco.Renderer | None = None
        self.task: Task | None = None
        self.controller: BoundedRedundancyController | None = None
        self._control_step = 0

    @property
    def _time(self) -> float:
        """Time since reset [s], counted in control steps so that it never drifts."""
        return self._control_step * self.control_dt

    def task_axes(self) -> tuple[str, ...]:
        """Free axes of the current task (after ``reset``; for LineTracking also before)."""
        task = self.task or self._make_task()
        return task.region.axes

    # -- to be provided by subclasses ---------------------------------------------------------------

    def _make_task(self) -> Task:
        raise NotImplementedError

    # -- Gymnasium API --------------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        self.task = self._make_task()
        self.controller = BoundedRedundancyController(
            self.kinematics,
            self.task.timing,
            self.task.region,
            kp=self.kp,
            self_motion_limit=self.self_motion_limit,
            dt=self.control_dt,
            implementation=self.controller_implementation,
        )
        self.plant.reset(self.task.q0)
        self._duration = self.task.timing.duration
        self._control_step = 0
        self._trace: list[FloatArray] = [np.array(self.data.site_xpos[self._site])]
        return self._measure(cost=0.0, collision=False)

    def step(self, action: NDArray[np.float32]) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self.controller is None or self.task is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        clipped = self._clipped_action(action)
        qdot_n = clipped * self.null_space_speed
        advance = self.plant.advance(
            self.controller, qdot_n, self._control_step, self.control_steps_per_action, BOUND_TOLERANCE
        )
        self._control_step += advance.steps
        cost, collision, limit_joint = float(advance.bound_exceeded), advance.collision, advance.limit_joint
        self._trace.append(np.array(self.data.site_xpos[self._site]))

        obs, info = self._measure(cost=cost, collision=collision)
        info["joint_limit_reached"] = limit_joint
        info["bound_stop"] = advance.bound_stop
        info["self_motion_scale"] = advance.mean_scale
        info["task_velocity_limited"] = advance.task_velocity_limited
        duration = self._duration
        at_goal = (
            self._time >= duration - 1e-9
            and float(np.linalg.norm(info["deviation"][:3])) <= GOAL_POSITION_TOLERANCE
            and float(np.linalg.norm(info["deviation"][3:])) <= GOAL_ORIENTATION_TOLERANCE
        )
        failed = (
            limit_joint is not None
            or advance.bound_stop
            or collision
            or (not at_goal and self._time >= duration + SETTLE_TIME)
        )
        terminated = at_goal or failed

        weights = self.reward_weights
        terms = {
            "reward_completion": weights.success if at_goal and not failed else (weights.failure if failed else 0.0),
            "reward_margin": self.agent_dt * weights.margin * info["joint_margin"],
            "reward_deviation": -self.agent_dt * weights.deviation * info["bound_usage"],
            "reward_action": -self.agent_dt * weights.action * float((clipped * clipped).sum() / clipped.size),
        }
        info.update(terms)
        if terminated:
            info["is_success"] = bool(at_goal and not failed)
        reward = float(sum(terms.values()))
        return obs, reward, bool(terminated), False, info

    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override]
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            height, width = self._render_size
            self._renderer = mujoco.Renderer(self.model, height, width)
            self._camera = mujoco.MjvCamera()
            mujoco.mjv_defaultFreeCamera(self.model, self._camera)
            self._camera.lookat[:] = (0.15, 0.0, 0.45)
            self._camera.distance, self._camera.azimuth, self._camera.elevation = 1.8, 155.0, -22.0
        self._renderer.update_scene(self.data, self._camera)
        self._draw_path(self._renderer.scene)
        image: NDArray[np.uint8] = self._renderer.render()
        return image

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- internals ---------------------------------------------------------------------------------

    def _clipped_action(self, action: NDArray[np.float32]) -> FloatArray:
        """``clip(action, -1, 1)`` as float64 (7,); a wrong shape or NaN raises. ``qdot_n`` is this times
        ``null_space_speed`` [rad/s]."""
        try:
            values = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(f"action must be a numeric array of shape (7,), got {action!r}") from exc
        if values.shape != (7,):
            raise InputError(f"action must have shape (7,), got shape {values.shape}")
        if not math.isfinite(np.add.reduce(values)):  # one reduction on the hot path; the details only on error
            bad = np.flatnonzero(~np.isfinite(values))
            raise InputError(f"action must be finite; entries {bad.tolist()} are {values[bad].tolist()}")
        result: FloatArray = np.minimum(np.maximum(values, -1.0), 1.0)  # = clip for finite values, without its wrapper
        return result

    def _measure(self, cost: float, collision: bool) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Observation and info at the current state: compiled when the controller is (equal to the reference
        ``_info``/``_observation`` to round-off: tests/envs/test_fast_observation.py)."""
        assert self.controller is not None
        if self.controller.packed is None:
            info = self._info(cost, collision)
            return self._observation(info), info
        chain, limits, _, task, frame_t, caps, free, _, work = self.controller.packed
        obs, values = fast_observation.measure(
            self.data.qpos, self.data.qvel, self._time, limits, chain, task, frame_t, caps, free, work
        )
        m = fast_observation.MEASUREMENT
        info = {
            "deviation": values[m["deviation"]],
            "bound_lower": values[m["bound_lower"]],
            "bound_upper": values[m["bound_upper"]],
            "bound_usage": float(values[m["bound_usage"].start]),
            "joint_margin": float(values[m["joint_margin"].start]),
            "cost": float(cost),
            "collision": bool(collision),
            "progress": float(values[m["progress"].start]),
            "ee_pos": values[m["ee_pos"]],
            "ee_quat": values[m["ee_quat"]],
            "target_pos": values[m["target_pos"]],
            "target_quat": values[m["target_quat"]],
            "time": self._time,
        }
        return obs, info

    def _info(self, cost: float, collision: bool) -> dict[str, Any]:
        """The reference measurement (the specification of :func:`fast_observation.measure`)."""
        assert self.controller is not None and self.task is not None
        q = np.array(self.data.qpos)
        deviation, lower, upper = self.controller.deviation(q, self._time)
        free = self.task.region.mask
        usage = np.abs(observation.normalised_deviation(deviation, lower, upper, free))[free]
        s, target_pos, target_quat, _ = self.task.timing.target(self._time)
        ee_quat = np.zeros(4)
        mujoco.mju_mat2Quat(ee_quat, self.data.site_xmat[self._site])
        return {
            "deviation": deviation,
            "bound_lower": lower,
            "bound_upper": upper,
            "bound_usage": float(usage.max(initial=0.0)),
            "joint_margin": float(observation.joint_margins(q, self.lower_limits, self.upper_limits).min()),
            "cost": float(cost),
            "collision": bool(collision),
            "progress": float(s),
            "ee_pos": np.array(self.data.site_xpos[self._site]),
            "ee_quat": ee_quat if ee_quat[0] >= 0 else -ee_quat,
            "target_pos": np.array(target_pos),
            "target_quat": np.array(target_quat),
            "time": self._time,
        }

    def _observation(self, info: dict[str, Any]) -> NDArray[np.float32]:
        assert self.task is not None and self.controller is not None
        q, qdot = np.array(self.data.qpos), np.array(self.data.qvel)
        region, timing = self.task.region, self.task.timing
        free = region.mask
        lower, upper = info["bound_lower"], info["bound_upper"]
        s = info["progress"]
        ahead = self._time + 1.0
        later_lower, later_upper = np.zeros(6), np.zeros(6)
        later_lower[free], later_upper[free] = region.bounds(timing.progress(ahead), ahead)
        remaining = timing.path.position(1.0) - timing.path.position(s)
        distance = float(np.linalg.norm(remaining))
        direction = region.frame(s).T @ (remaining / distance) if distance > 1e-9 else np.zeros(3)
        return observation.build(
            {
                "joint_position": q / self.upper_limits,
                "joint_velocity": qdot / self.velocity_limits,
                "joint_margin": observation.joint_margins(q, self.lower_limits, self.upper_limits),
                "progress": np.array([s]),
                "deviation": observation.normalised_deviation(info["deviation"], lower, upper, free),
                "bound_lower": lower,
                "bound_upper": upper,
                "bound_rate": (later_upper - later_lower) - (upper - lower),
                "free_axes": free.astype(float),
                "path_direction": direction,
                "tcp_position": info["ee_pos"] / observation.WORKSPACE_SCALE,
                "target_quaternion": info["target_quat"],
            }
        )

    def _draw_path(self, scene: mujoco.MjvScene) -> None:
        """Add the desired line (green), the target (red dot) and the TCP trace (yellow) to ``scene``."""
        assert self.task is not None
        path = self.task.timing.path
        points = [path.position(float(s)) for s in np.linspace(0.0, 1.0, 21)]
        segments = [(a, b, 0.004, (0.1, 0.8, 0.2, 0.8)) for a, b in itertools.pairwise(points)]
        trace = [*self._trace[:: max(1, len(self._trace) // 100)], self._trace[-1]]
        segments += [(a, b, 0.003, (1.0, 0.85, 0.1, 1.0)) for a, b in itertools.pairwise(trace)]
        identity = np.eye(3).ravel()
        for start, end, width, rgba in segments:
            if scene.ngeom >= scene.maxgeom:
                return
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), identity, np.array(rgba))
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, width, np.asarray(start), np.asarray(end))
            scene.ngeom += 1
        if scene.ngeom < scene.maxgeom:
            target = self.task.timing.target(self._time)[1]
            mujoco.mjv_initGeom(
                scene.geoms[scene.ngeom],
                mujoco.mjtGeom.mjGEOM_SPHERE,
                np.array([0.012, 0, 0]),
                target,
                identity,
                np.array([0.9, 0.1, 0.1, 1.0]),
            )
            scene.ngeom += 1


__all__ = ["BOUND_TOLERANCE", "BoundedRedundancyEnv", "RewardWeights"]
