"""Shared machinery of the bfr_gym environments: the agent's action is the null-space velocity ``qdot_n``.

Data path per agent step: action -> ``qdot_n`` -> controller (eqs. 5-12, at ``control_rate``) ->
``qdot_c`` -> plant -> observation. The controller's saturation keeps every free-direction deviation
inside its bounds whatever the action, so exploration is safe for the path constraints by construction.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any, NamedTuple, cast

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from bfr_gym.control.controller import DEFAULT_TRACKING_TOLERANCE, BoundedRedundancyController, controller_gains
from bfr_gym.control.inputs import Gains
from bfr_gym.core.jit import Specialised
from bfr_gym.envs import actions, measurement, observation, outcome, overlay, rendering
from bfr_gym.envs.mujoco_calls import with_contact_count
from bfr_gym.envs.plant import FEEDBACK_NAMES, PLANT_NAMES, Advance, DynamicPlant, make_plant
from bfr_gym.envs.reward import RewardWeights
from bfr_gym.envs.servo import ModelUncertainty
from bfr_gym.envs.task import Task
from bfr_gym.errors import ConfigurationError, InputError
from bfr_gym.robot.catalog import RobotSpec, load_robot
from bfr_gym.robot.kinematics import Kinematics
from bfr_gym.robot.mjcf import MAX_TOOL_LENGTH, TIMESTEP
from bfr_gym.robot.reach import ArmReach
from bfr_gym.validation import real_array, real_number

FloatArray = NDArray[np.float64]

#: Largest amount a free-direction deviation may exceed its bound before a step costs 1 [m, rad].
BOUND_TOLERANCE = 1e-5
SETTLE_TIME = outcome.SETTLE_TIME


class EnvSnapshot(NamedTuple):
    """An episode's state (:meth:`BoundedRedundancyEnv.snapshot`); the controller keeps none between steps."""

    task: Task
    plant_state: FloatArray
    control_step: int
    trace_length: int
    needs_reset: bool


class BoundedRedundancyEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """Base class: subclasses provide :meth:`_make_task`. See :class:`LineTrackingEnv` for the docs."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 25}  # noqa: RUF012 (Gymnasium's convention)

    def __init__(
        self,
        *,
        robot: RobotSpec = "lwr4plus",
        tool_length: float | None = None,
        kp: float | ArrayLike = 100.0,
        self_motion_limit: float | ArrayLike = 1.0,
        tracking_tolerance: float | ArrayLike = DEFAULT_TRACKING_TOLERANCE,
        null_space_speed: float | ArrayLike | None = None,
        plant: str = "kinematic",
        feedback: str = "commanded",
        mass_scale: tuple[float, float] | None = None,
        servo_gain_scale: tuple[float, float] | None = None,
        control_rate: float = 500.0,
        action_rate: float = 25.0,
        reward_weights: RewardWeights | Mapping[str, float] | None = None,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (480, 640),
        controller_implementation: str = "auto",
    ) -> None:
        # Every kwarg is checked here, so that a bad one fails at gymnasium.make, not at reset or step.
        if not isinstance(plant, str) or plant not in PLANT_NAMES:
            raise ConfigurationError(f"unknown plant {plant!r}; accepted are {PLANT_NAMES}")
        if feedback not in FEEDBACK_NAMES:
            raise ConfigurationError(f"unknown feedback {feedback!r}; accepted are {FEEDBACK_NAMES}")
        #: Per-episode scale factors of the simulated arm (:class:`bfr_gym.envs.servo.ModelUncertainty`).
        self.model_uncertainty = ModelUncertainty.of(mass_scale, servo_gain_scale)
        if plant == "kinematic" and (feedback != "commanded" or self.model_uncertainty.enabled):
            raise ConfigurationError(
                "feedback, mass_scale and servo_gain_scale act on the dynamic plant only; pass plant='dynamic' "
                "(the kinematic plant's joints are the commanded ones, without masses or servos)"
            )
        rendering.check_render_mode(render_mode, self.metadata["render_modes"])
        if controller_implementation not in ("auto", "reference"):
            raise ConfigurationError(
                f"controller_implementation must be 'auto' or 'reference', got {controller_implementation!r}"
            )
        if tool_length is not None:
            tool_length = real_number(
                "tool_length", tool_length, low=0.0, low_inclusive=True, high=MAX_TOOL_LENGTH, unit="m"
            )
        #: The robot (:func:`bfr_gym.robot.catalog.load_robot`): everything below reads its one MJCF file.
        self.arm = load_robot(robot, tool_length)
        control_rate = real_number("control_rate", control_rate, low=500.0, low_inclusive=True, high=1e5, unit="Hz")
        action_rate = real_number("action_rate", action_rate, low=0.0, high=control_rate, unit="Hz")
        substeps = control_rate / action_rate
        if abs(substeps - round(substeps)) >= 1e-9:
            raise ConfigurationError(
                f"action_rate must divide control_rate ({control_rate} Hz) into a whole number of steps, "
                f"got {action_rate!r}"
            )
        self.control_dt = 1.0 / control_rate
        if plant == "dynamic" and abs(self.control_dt / TIMESTEP - round(self.control_dt / TIMESTEP)) > 1e-9:
            raise ConfigurationError(f"the dynamic plant needs control_rate dividing {1 / TIMESTEP:.0f} Hz")
        self.control_steps_per_action = round(substeps)
        self.agent_dt = self.control_dt * self.control_steps_per_action
        self.kp, self.self_motion_limit, self.tracking_tolerance = controller_gains(
            kp, self_motion_limit, tracking_tolerance, self.control_dt
        )
        self._gains = Gains(self.kp, self.self_motion_limit, self.tracking_tolerance, self.control_dt)
        self.controller_implementation = controller_implementation
        self.reward_weights = RewardWeights.of(reward_weights)
        self.render_mode = render_mode
        self._render_size = rendering.check_render_size(render_size)
        # The instance lists only the modes that work here: Gymnasium's checker makes each one it lists.
        self.metadata = {**self.metadata, "render_modes": rendering.render_modes(), "render_fps": round(action_rate)}

        self.kinematics = Kinematics(self.arm)
        self.reach = ArmReach.of(self.arm)
        self.model = self._compile_model()
        self.data = mujoco.MjData(self.model)
        self.lower_limits, self.upper_limits = self.kinematics.position_limits()
        self.velocity_limits = self.kinematics.velocity_limits()
        self.plant = make_plant(plant, self.model, self.data, self.velocity_limits, controller_implementation, feedback)
        #: This episode's ``(mass, servo gain)`` factors (:meth:`ModelUncertainty.draw`); None without uncertainty.
        self.model_scales: tuple[FloatArray, FloatArray] | None = None
        #: ``qdot_n = action * null_space_speed`` [rad/s], (7,).
        self.null_space_speed = self.velocity_limits if null_space_speed is None else _speeds(null_space_speed)

        self.action_space = cast(spaces.Space[NDArray[np.float32]], spaces.Box(-1.0, 1.0, (7,), np.float32))
        self.observation_space = cast(spaces.Space[NDArray[np.float32]], observation.observation_space())
        self._site = self.model.site("tcp").id
        self._tcp_position = self.data.site_xpos[self._site]  # a view: MuJoCo's properties build one per access
        self._measure_compiled = Specialised(measurement.measure, key=3)
        self._renderer: rendering.View | None = None  # opened by the first render()
        self.task: Task | None = None
        self.controller: BoundedRedundancyController | None = None
        self._control_step = 0
        self._needs_reset = True

    def __getstate__(self) -> dict[str, Any]:
        # The view would unpickle as an array of its own, detached from the copy's data.
        return {k: v for k, v in self.__dict__.items() if k != "_tcp_position"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._tcp_position = self.data.site_xpos[self._site]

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

    def _compile_model(self) -> mujoco.MjModel:
        """The MuJoCo model of :attr:`arm`'s file that the plant, the contact check and the renderer share, with the
        contact count the dynamic plant reads (:func:`~bfr_gym.envs.mujoco_calls.add_contact_count`): override to
        add to the world (:mod:`bfr_gym.envs.obstacles`)."""
        return with_contact_count(self.arm.mjcf)

    # -- Gymnasium API --------------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        if options is not None and (not isinstance(options, dict) or options):
            raise InputError(
                f"reset() takes no options (the task comes from the env's kwargs and the seed), got {options!r}"
            )
        super().reset(seed=seed)
        self.task = self._make_task()
        self.controller = BoundedRedundancyController.with_gains(
            self.kinematics, self.task.timing, self.task.region, self._gains, lookahead=measurement.RATE_HORIZON
        )
        if self.model_uncertainty.enabled and isinstance(self.plant, DynamicPlant):
            self.model_scales = self.model_uncertainty.draw(self.np_random, self.plant.links, self.model.nu)
            self.plant.perturb(*self.model_scales)
        self.plant.reset(self.task.q0)
        self._duration = self.task.timing.duration
        self._control_step = 0
        self._needs_reset = False
        self._trace: list[FloatArray] = [self._tcp_position.copy()]
        obs, info = self._measure(0.0, False)
        # The same keys, types and shapes as every step's info (vector envs stack them).
        info.update(joint_limit_reached=-1, bound_stop=False, self_motion_scale=1.0, task_velocity_limited=False)
        info["is_success"] = False
        info.update(dict.fromkeys(self._get_rew(info, np.zeros(7), succeeded=False, failed=False), 0.0))
        if self.render_mode == "human":  # Gymnasium's human mode redraws by itself after every reset and step
            self.render()
        return obs, info

    def step(self, action: NDArray[np.float32]) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self._needs_reset or self.controller is None:
            raise gym.error.ResetNeeded("call reset() before step(): the episode has not started or has terminated")
        clipped = self._clipped_action(action)
        advance = self._advance(clipped * self.null_space_speed)
        cost, collision, limit_joint = float(advance.bound_exceeded), advance.collision, advance.limit_joint
        obs, info = self._measure(cost, collision, advance.measured)
        info["joint_limit_reached"] = -1 if limit_joint is None else limit_joint
        info["bound_stop"] = advance.bound_stop
        info["self_motion_scale"] = advance.mean_scale
        info["task_velocity_limited"] = advance.task_velocity_limited
        terminated, succeeded, failed = outcome.outcome(
            self._time, self._duration, info["deviation"], info["joint_limit_reached"], advance.bound_stop, collision
        )
        self._needs_reset = terminated = bool(terminated)
        info["is_success"] = bool(succeeded)
        failed = bool(failed)
        terms = self._get_rew(info, clipped, succeeded=info["is_success"], failed=failed)
        info.update(terms)
        if self.render_mode == "human":
            self.render()
        return obs, float(sum(terms.values())), bool(terminated), False, info

    def snapshot(self) -> EnvSnapshot:
        """The state of the running episode, for :meth:`restore`: lets planners and attackers try actions
        and come back (a copy of the env would do the same, at the cost of copying the model)."""
        if self.task is None:
            raise gym.error.ResetNeeded("call reset() before snapshot()")
        return EnvSnapshot(self.task, self.plant.save(), self._control_step, len(self._trace), self._needs_reset)

    def restore(self, snapshot: EnvSnapshot) -> None:
        """Return to a :meth:`snapshot` of the same episode (the task must be the one it was taken in)."""
        if snapshot.task is not self.task:
            raise InputError("restore() takes a snapshot of the current episode; this one is of another task")
        self.plant.load(snapshot.plant_state)
        self._control_step, self._needs_reset = snapshot.control_step, snapshot.needs_reset
        del self._trace[snapshot.trace_length :]

    def _get_rew(self, info: dict[str, Any], action: FloatArray, *, succeeded: bool, failed: bool) -> dict[str, float]:
        """The reward's terms (their sum is the reward; each goes into ``info`` under its name, which must
        start with ``reward_``): override to shape the reward. ``action`` is the clipped action (7,)."""
        terms = outcome.reward_terms(
            self.reward_weights, self.agent_dt, info["joint_margin"], info["bound_usage"], action, succeeded, failed
        )
        return {name: float(value) for name, value in terms.items()}

    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override]
        """``rgb_array``: the frame, (height, width, 3) uint8 (``render_size``); ``human``: redraw the window
        (at most ``render_fps`` times per second) and return None. What is drawn: :mod:`bfr_gym.envs.overlay`."""
        if self.render_mode is None:
            return None
        if self._renderer is None:
            fps = self.metadata["render_fps"]
            self._renderer = rendering.open_view(self.render_mode, self.model, self.data, self._render_size, fps)
        return self._renderer.show(self.data, self.task, self._draw_path())

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- internals ---------------------------------------------------------------------------------

    def _advance(self, qdot_n: FloatArray) -> Advance:
        """One agent period of the plant with ``qdot_n`` [rad/s] (7,) held (the native vector env calls this for
        each sub-env on the dynamic plant)."""
        assert self.controller is not None
        advance = self.plant.advance(
            self.controller, qdot_n, self._control_step, self.control_steps_per_action, BOUND_TOLERANCE
        )
        self._control_step += advance.steps
        self._trace.append(self._tcp_position.copy())
        return advance

    def _measurement(
        self, measured: tuple[NDArray[np.float32], FloatArray] | None = None
    ) -> tuple[NDArray[np.float32], FloatArray]:
        """The observation (62,) float32 and measurement vector (:func:`bfr_gym.envs.measurement.measure`) at the
        current state, or the plant's ``measured`` ones of it."""
        if measured is not None:
            return measured
        assert self.controller is not None
        inputs = self.controller.inputs_for(self._control_step, 1)
        obs, values = self._measure_compiled(self.data.qpos, self.data.qvel, self._control_step, inputs)
        return obs, values

    def _clipped_action(self, action: NDArray[np.float32]) -> FloatArray:
        """``clip(action, -1, 1)`` as float64 (7,); a wrong shape or NaN raises. ``qdot_n`` is this times
        ``null_space_speed`` [rad/s]."""
        return actions.clipped("action", action, (7,))

    def _measure(
        self, cost: float, collision: bool, measured: tuple[NDArray[np.float32], FloatArray] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Observation and info at the current state (:func:`bfr_gym.envs.measurement.measure`), or from the
        plant's ``measured`` ``(observation, measurement vector)`` of it."""
        obs, values = self._measurement(measured)
        m = measurement.MEASUREMENT
        info = {
            "deviation": values[m["deviation"]],
            "bound_lower": values[m["bound_lower"]],
            "bound_upper": values[m["bound_upper"]],
            "bound_usage": float(values[m["bound_usage"].start]),
            "joint_margin": float(values[m["joint_margin"].start]),
            "cost": float(cost),
            "collision": bool(collision),
            "progress": float(values[m["progress"].start]),
            "tracking_error": values[m["tracking_error"]],
            "ee_pos": values[m["ee_pos"]],
            "ee_quat": values[m["ee_quat"]],
            "target_pos": values[m["target_pos"]],
            "target_quat": values[m["target_quat"]],
            "time": self._time,
        }
        return obs, info

    @functools.cached_property
    def _probe_data(self) -> mujoco.MjData:
        return mujoco.MjData(self.model)

    def _collision_free(self, q: FloatArray) -> bool:
        """Whether the robot at ``q`` [rad] (7,) touches neither itself nor the floor, evaluated on a probe copy
        of the MuJoCo data (the episode's stays as it is): for the task samplers of subclasses."""
        probe = self._probe_data
        probe.qpos[:] = q
        mujoco.mj_kinematics(self.model, probe)
        mujoco.mj_collision(self.model, probe)
        return bool(probe.ncon == 0)

    def _draw_path(self) -> list[overlay.Shape]:
        """What is drawn over the robot: path, target, TCP trace and bounds (none before ``reset``)."""
        if self.task is None:
            return []
        position, rotation = self.data.site_xpos[self._site], self.data.site_xmat[self._site].reshape(3, 3)
        return overlay.task_shapes(self.task, self._time, self._trace, position, rotation)


def _speeds(value: float | ArrayLike) -> FloatArray:
    """``null_space_speed`` as (7,) positive speeds [rad/s] from a scalar or one per joint."""
    try:
        array = real_array("null_space_speed", value, np.shape(value))
    except ValueError as exc:
        raise ConfigurationError(f"null_space_speed must be a scalar or (7,) [rad/s]: {exc}") from exc
    if array.shape not in ((), (7,)) or np.any(array <= 0.0):
        raise ConfigurationError(f"null_space_speed must be > 0 [rad/s], a scalar or one per joint (7,); got {value!r}")
    return np.array(np.broadcast_to(array, (7,)))


__all__ = ["BOUND_TOLERANCE", "BoundedRedundancyEnv", "EnvSnapshot"]
