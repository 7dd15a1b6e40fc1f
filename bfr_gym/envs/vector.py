"""The native vector env: ``gymnasium.make_vec(id, num_envs=n, vectorization_mode="vector_entry_point")``.

On the kinematic plant all ``n`` envs advance in one compiled call per agent step
(:func:`bfr_gym.envs.batch_kernel.advance_batch`, threaded over the envs), instead of ``n`` trips through Python,
gymnasium's wrappers and the info dict: the Python around the compiled loop cost about as much as the loop itself.
On the dynamic plant each sub-env's own plant advances it (its agent period is one compiled call that runs
MuJoCo's physics on the sub-env's own data, :mod:`bfr_gym.envs.dynamic_step`), the sub-envs shared out among
Python threads: that call releases Python's lock, so the threads step sub-envs side by side.

Each sub-env is the single env (``gymnasium.make(id)``'s unwrapped env): its reset draws the task, builds the
controller and measures; its controller samples the task windows the kernel reads; the step, measurement, outcome
and reward are the single env's functions. So sub-env ``k`` reset with seed ``s`` gives exactly what
``gymnasium.make(id)`` reset with seed ``s`` gives, step for step (``tests/envs/test_vector.py``), with its time
limit (``max_episode_steps``).
On the kinematic plant the contact check after each agent period is one MuJoCo call for all sub-envs
(:mod:`bfr_gym.envs.contacts`), and the sub-envs' own MuJoCo data get their joint states back only when read
(:attr:`NativeVectorEnv.envs`).

Autoreset follows Gymnasium 1.x (``metadata["autoreset_mode"]``): ``NEXT_STEP`` (the default, as
``SyncVectorEnv``) resets a sub-env on the step after its episode ended, returning its reset observation and
info with reward 0; ``DISABLED`` leaves that to ``reset(options={"reset_mask": mask})``. Infos follow Gymnasium's
vector convention: each key holds an array over the envs, with a boolean mask ``_key``.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Any

import gymnasium as gym
import mujoco
import numba
import numpy as np
from gymnasium.envs.registration import load_env_creator
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from bfr_gym.control.inputs import TaskSamples
from bfr_gym.core.jit import Specialised
from bfr_gym.envs import actions, batch_kernel, measurement, outcome
from bfr_gym.envs.base import BOUND_TOLERANCE, BoundedRedundancyEnv
from bfr_gym.envs.contacts import ContactBatch
from bfr_gym.envs.task import Task
from bfr_gym.errors import ConfigurationError, InputError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
#: Envs per chunk that a numba thread takes at a time: small chunks balance the threads when another process
#: holds one of the cores (equal halves would wait for the slower thread).
CHUNK = 2


class NativeVectorEnv(VectorEnv[NDArray[np.float32], NDArray[np.float32], NDArray[Any]]):
    """``num_envs`` bfr_gym envs stepped together: on the kinematic plant in one compiled call.

    Args:
        entry_point: The single env's class or its ``"module:Class"`` (a :class:`BoundedRedundancyEnv`).
        num_envs: Number of sub-envs, >= 1.
        max_episode_steps: Agent steps after which an episode is truncated (``gymnasium.make``'s ``TimeLimit``);
            None for no limit.
        autoreset_mode: ``"NextStep"`` (default) or ``"Disabled"``.
        threads: Threads that step the sub-envs (None: one per core): numba's for the kinematic plant, Python
            threads taking sub-envs in turn for the dynamic plant (its compiled period runs without Python's lock).
        **env_kwargs: The single env's kwargs (``render_mode`` None).

    Raises:
        ConfigurationError: for a render mode, a reward override, or bad counts; the single env's own errors for
            its kwargs.
    """

    def __init__(
        self,
        entry_point: str | type[BoundedRedundancyEnv],
        num_envs: int,
        *,
        max_episode_steps: int | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        threads: int | None = None,
        **env_kwargs: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ConfigurationError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if max_episode_steps is not None and (not isinstance(max_episode_steps, int) or max_episode_steps < 1):
            raise ConfigurationError(f"max_episode_steps must be None or an int >= 1, got {max_episode_steps!r}")
        most = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
        if threads is not None and (not isinstance(threads, int) or not 1 <= threads <= most):
            raise ConfigurationError(f"threads must be None or 1 to {most}, got {threads!r}")
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError as exc:
            raise ConfigurationError(
                f"autoreset_mode must be 'NextStep' or 'Disabled', got {autoreset_mode!r}"
            ) from exc
        if self.autoreset_mode is AutoresetMode.SAME_STEP:
            raise ConfigurationError("autoreset_mode SameStep is not supported; use 'NextStep' or 'Disabled'")
        if env_kwargs.get("render_mode") is not None:
            raise ConfigurationError(
                "the native vector env does not render; for a render mode use "
                "gymnasium.make_vec(..., vectorization_mode='sync')"
            )
        if env_kwargs.get("controller_implementation", "auto") != "auto":
            raise ConfigurationError(
                "the native vector env runs the compiled controller (controller_implementation='auto')"
            )
        factory = load_env_creator(entry_point) if isinstance(entry_point, str) else entry_point
        made = [factory(**env_kwargs) for _ in range(num_envs)]
        self._envs: list[BoundedRedundancyEnv] = [env for env in made if isinstance(env, BoundedRedundancyEnv)]
        self._envs_behind = False  # the sub-envs' own state lags the vector env's (see envs)
        if len(self._envs) != num_envs:
            raise ConfigurationError(f"{entry_point!r} is no bfr_gym env (BoundedRedundancyEnv)")
        first = self._envs[0]
        if type(first)._get_rew is not BoundedRedundancyEnv._get_rew:
            raise ConfigurationError(
                f"{type(first).__name__} overrides _get_rew; the native vector env computes the default reward"
            )
        self.num_envs, self.max_episode_steps, self.threads = num_envs, max_episode_steps, threads
        self.single_observation_space, self.single_action_space = first.observation_space, first.action_space
        self.observation_space = batch_space(first.observation_space, num_envs)
        self.action_space = batch_space(first.action_space, num_envs)
        self.metadata = {**first.metadata, "autoreset_mode": self.autoreset_mode}
        self.render_mode = None
        self.closed = False
        self._steps, self._dt = first.control_steps_per_action, first.control_dt
        self._out = batch_kernel.empty_result(num_envs)
        self._advance = Specialised(batch_kernel.advance_batch, key=18)  # numba's dispatch costs more than a step
        self._stack: batch_kernel.TaskStack | None = None
        self._stale = np.ones(num_envs, dtype=np.bool_)  # the stack's row is not the controller's window
        self._dynamic = env_kwargs.get("plant", "kinematic") == "dynamic"
        self._pool_size = threads or most
        self._pool = ThreadPoolExecutor(self._pool_size) if self._dynamic else None
        # One MuJoCo call checks every kinematic sub-env's contacts where the robot's file allows (contacts.py);
        # the dynamic plant checks its own after every control period.
        batch_contacts = not self._dynamic and ContactBatch.supports(first.model)
        self._contacts = ContactBatch(first.arm.mjcf, num_envs) if batch_contacts else None
        self._control_step = np.zeros(num_envs, dtype=np.int64)
        self._time = np.zeros(num_envs)  # each sub-env's MuJoCo time, summed as the single env's plant sums it
        self._duration = np.zeros(num_envs)
        self._elapsed = np.zeros(num_envs, dtype=np.int64)
        self._started = np.zeros(num_envs, dtype=np.bool_)
        self._autoreset = np.zeros(num_envs, dtype=np.bool_)
        self._obs = np.zeros((num_envs, *first.observation_space.shape), dtype=np.float32)  # type: ignore[misc]

    @property
    def envs(self) -> list[BoundedRedundancyEnv]:
        """The sub-envs (each the single env), brought up to date: the step keeps their joint states, times and
        control steps in the vector env's arrays and writes them back (with MuJoCo's kinematics) only here."""
        if self._envs_behind:
            for k in range(self.num_envs):
                self._write_back(k)
            self._envs_behind = False
        return self._envs

    @property
    def tasks(self) -> list[Task | None]:
        """Each sub-env's current task (None before its first reset): no write-back needed, a task changes
        only at a reset."""
        return [env.task for env in self._envs]

    # -- Gymnasium API --------------------------------------------------------------------------------

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset every sub-env (``seed + k`` for sub-env ``k`` with an int seed, or one seed per sub-env), or
        those of ``options={"reset_mask": mask}`` (n,) bool."""
        mask = _reset_mask(options, self.num_envs)
        if seed is None or isinstance(seed, int):
            seeds: list[int | None] = [None if seed is None else seed + k for k in range(self.num_envs)]
        elif isinstance(seed, (list, tuple)) and len(seed) == self.num_envs:
            seeds = list(seed)
        else:
            raise InputError(f"seed must be None, an int or a list of {self.num_envs} seeds, got {seed!r}")
        if seed is not None:
            self._np_random_seed = seeds[0] if isinstance(seeds[0], int) else -1
        infos: dict[str, Any] = {}
        for k in np.flatnonzero(mask):
            self._reset_one(int(k), seeds[k], infos)
        return self._obs.copy(), infos

    def step(self, actions_: Any) -> tuple[NDArray[np.float32], FloatArray, BoolArray, BoolArray, dict[str, Any]]:
        n = self.num_envs
        if not self._started.all():
            raise gym.error.ResetNeeded("call reset() before step(): some sub-envs have not started")
        clipped = actions.clipped("actions", actions_, (n, 7))
        resetting = self._autoreset.copy()
        if self.autoreset_mode is AutoresetMode.DISABLED and resetting.any():
            raise gym.error.ResetNeeded(
                f"sub-envs {np.flatnonzero(resetting).tolist()} have ended: reset them (options={{'reset_mask': ...}})"
            )
        active = ~resetting
        out, qdot_n = self._out, clipped * self._envs[0].null_space_speed
        if self._dynamic:
            collision, mean_scale = self._advance_dynamic(active, qdot_n)
        else:
            self._advance_kinematic(active, qdot_n)
            collision, mean_scale = self._collide(active), out.scale_sum / self._steps
        infos = self._step_info(out, collision, mean_scale)
        infos.update({f"_{key}": np.ones(n, dtype=np.bool_) for key in list(infos)})
        time = self._control_step * self._dt
        terminated, succeeded, failed = outcome.outcome(
            time, self._duration, infos["deviation"], infos["joint_limit_reached"], infos["bound_stop"], collision
        )
        infos["is_success"] = succeeded
        terms = outcome.reward_terms(
            self._envs[0].reward_weights, self._envs[0].agent_dt, infos["joint_margin"], infos["bound_usage"],
            clipped, succeeded, failed,
        )  # fmt: skip
        infos.update(terms)
        infos.update({f"_{key}": np.ones(n, dtype=np.bool_) for key in ("is_success", *terms)})
        rewards = ((terms["reward_completion"] + terms["reward_margin"]) + terms["reward_deviation"]) + terms[
            "reward_action"
        ]
        self._elapsed += 1
        limit = self.max_episode_steps
        truncated = np.zeros(n, dtype=np.bool_) if limit is None else self._elapsed >= limit
        self._obs[active] = self._observe(active, out.obs, infos)
        for k in np.flatnonzero(resetting):  # NEXT_STEP: this step is their reset
            self._reset_one(int(k), None, infos)
        rewards[resetting], terminated[resetting], truncated[resetting] = 0.0, False, False
        for k in np.flatnonzero(active & terminated):
            self._envs[k]._needs_reset = True
        self._autoreset = terminated | truncated
        return self._obs.copy(), rewards, terminated, truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        if self._pool is not None:
            self._pool.shutdown()
        for env in self._envs:
            env.close()

    # -- internals ---------------------------------------------------------------------------------

    def _reset_one(self, k: int, seed: int | None, infos: dict[str, Any]) -> None:
        """Reset sub-env ``k`` through the single env's ``reset``; its observation and info into row ``k``."""
        env = self._envs[k]
        obs, info = env.reset(seed=seed)
        self._obs[k] = obs
        self._out.q[k], self._out.qvel[k] = env.data.qpos, env.data.qvel
        self._control_step[k], self._elapsed[k], self._duration[k] = 0, 0, env.task.timing.duration  # type: ignore[union-attr]
        self._time[k] = env.data.time
        self._started[k], self._autoreset[k], self._stale[k] = True, False, True
        for key, value in info.items():
            if key not in infos:
                dtype = value.dtype if isinstance(value, np.ndarray) else type(value)
                infos[key] = np.zeros((self.num_envs, *np.shape(value)), dtype=dtype)
                infos[f"_{key}"] = np.zeros(self.num_envs, dtype=np.bool_)
            infos[key][k], infos[f"_{key}"][k] = value, True

    def _advance_kinematic(self, active: BoolArray, qdot_n: FloatArray) -> None:
        """The active sub-envs' agent period on the kinematic plant, in one compiled call, into :attr:`_out`."""
        out, stack = self._out, self._prepare(active)
        robot, gains = self._envs[0].controller.inputs.robot, self._envs[0].controller.inputs.gains  # type: ignore[union-attr]
        threads = numba.get_num_threads()
        chunk = numba.get_parallel_chunksize()
        try:
            numba.set_num_threads(self.threads or threads)
            numba.set_parallel_chunksize(CHUNK)
            self._advance(
                active, self._control_step, qdot_n, self._steps, BOUND_TOLERANCE, robot, gains, stack.first,
                stack.progress, stack.position, stack.quat, stack.velocity, stack.frame_t, stack.bounds,
                stack.remaining, stack.free_count, stack.axes, stack.work, out,
            )  # fmt: skip
        finally:
            numba.set_parallel_chunksize(chunk)
            numba.set_num_threads(threads)
        self._control_step[active] += out.done[active]
        self._time[active] += out.done[active] * self._dt
        self._envs_behind = True

    def _advance_dynamic(self, active: BoolArray, qdot_n: FloatArray) -> tuple[BoolArray, FloatArray]:
        """The active sub-envs' agent period on the dynamic plant, each by its own plant and measurement (the
        single env's, on the sub-env's own MuJoCo data), into :attr:`_out`; their collisions and mean self-motion
        scales (n,)."""
        out, n = self._out, self.num_envs
        collision, mean_scale = np.zeros(n, dtype=np.bool_), np.zeros(n)

        def advance(envs: list[int]) -> None:
            for k in envs:
                env = self._envs[k]
                advance = env._advance(qdot_n[k])
                out.obs[k], out.values[k] = env._measurement(advance.measured)
                out.done[k], out.joint[k] = advance.steps, advance.limit_joint or 0
                out.exceeded[k], out.bound_stop[k] = advance.bound_exceeded, advance.bound_stop
                out.limited[k], collision[k] = advance.task_velocity_limited, advance.collision
                mean_scale[k] = advance.mean_scale
                self._control_step[k] = env._control_step

        rows = np.flatnonzero(active).tolist()
        assert self._pool is not None  # made for the dynamic plant
        list(self._pool.map(advance, [rows[t :: self._pool_size] for t in range(self._pool_size)]))
        return collision, mean_scale

    def _prepare(self, active: BoolArray) -> batch_kernel.TaskStack:
        """Each active sub-env's task window for this step (the controller's, re-sampled as the single env's is),
        copied into the stack where it changed. Only the sub-envs whose row is stale or does not cover this
        step's control steps ask their controller (which would re-sample exactly those)."""
        stack, steps, count = self._stack, self._control_step, self._steps + 1
        if stack is None:
            need = active
        else:
            ends = stack.first + stack.rows
            need = active & (self._stale | (steps < stack.first) | (steps + count > ends))
        tasks: dict[int, TaskSamples] = {}
        for k in np.flatnonzero(need).tolist():
            controller = self._envs[k].controller
            assert controller is not None
            tasks[k] = controller.inputs_for(int(steps[k]), count).task
        rows = {task.progress.shape[0] for task in tasks.values()}
        if stack is None or rows - {stack.rows}:  # the first step (all envs sample windows of one length)
            if len(rows) != 1 or len(tasks) != int(active.sum()):
                raise AssertionError(f"sub-envs sampled task windows of {sorted(rows)} rows in their first step")
            stack = self._stack = batch_kernel.TaskStack(self.num_envs, rows.pop())
        for k, task in tasks.items():
            stack.load(k, task)
            self._stale[k] = False
        return stack

    def _collide(self, active: BoolArray) -> BoolArray:
        """Whether each active sub-env touches itself or the floor at its new joint state, as the kinematic plant
        checks after each agent period: all in one MuJoCo call where the robot's file allows, else per sub-env."""
        if self._contacts is not None:
            return self._contacts.touching(self._out.q) & active
        collision = np.zeros(self.num_envs, dtype=np.bool_)
        for k in np.flatnonzero(active).tolist():
            collision[k] = self._write_back(k)
        return collision

    def _observe(
        self, active: BoolArray, kernel_obs: NDArray[np.float32], infos: dict[str, Any]
    ) -> NDArray[np.float32]:
        """The active sub-envs' observations from the kernel's (n, 62); subclasses append their own entries and
        info keys here (after :meth:`_collide`, so the sub-envs' MuJoCo data hold the new state where they need it)."""
        return kernel_obs[active]

    def _write_back(self, k: int) -> bool:
        """Sub-env ``k``'s joint state, time and control step into it, with its kinematics and contacts evaluated;
        whether it touches itself or the floor."""
        env = self._envs[k]
        model, data = env.model, env.data
        data.qpos[:], data.qvel[:], data.time = self._out.q[k], self._out.qvel[k], self._time[k]
        env._control_step = int(self._control_step[k])
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        return bool(data.ncon > 0)

    def _step_info(self, out: batch_kernel.BatchResult, collision: BoolArray, mean_scale: FloatArray) -> dict[str, Any]:
        """The single env's step info keys, as arrays over the sub-envs (rows of resetting envs are replaced)."""
        values, m = out.values.copy(), measurement.MEASUREMENT
        return {
            "deviation": values[:, m["deviation"]],
            "bound_lower": values[:, m["bound_lower"]],
            "bound_upper": values[:, m["bound_upper"]],
            "bound_usage": values[:, m["bound_usage"].start],
            "joint_margin": values[:, m["joint_margin"].start],
            "cost": out.exceeded.astype(np.float64),
            "collision": collision,
            "progress": values[:, m["progress"].start],
            "tracking_error": values[:, m["tracking_error"]],
            "ee_pos": values[:, m["ee_pos"]],
            "ee_quat": values[:, m["ee_quat"]],
            "target_pos": values[:, m["target_pos"]],
            "target_quat": values[:, m["target_quat"]],
            "time": self._control_step * self._dt,
            "joint_limit_reached": np.where(out.joint > 0, out.joint, -1),
            "bound_stop": out.bound_stop.copy(),
            "self_motion_scale": mean_scale,
            "task_velocity_limited": out.limited.copy(),
        }


def _reset_mask(options: dict[str, Any] | None, n: int) -> BoolArray:
    """``options``' ``reset_mask`` (n,) bool (all envs without one); any other option is refused."""
    if options is None:
        return np.ones(n, dtype=np.bool_)
    if not isinstance(options, dict) or set(options) - {"reset_mask"}:
        raise InputError(f"reset() takes only the option 'reset_mask' (the task comes from the seed), got {options!r}")
    mask = np.asarray(options.get("reset_mask", np.ones(n, dtype=np.bool_)))
    if mask.dtype != np.bool_ or mask.shape != (n,):
        raise InputError(f"reset_mask must be a bool array of shape ({n},), got {options['reset_mask']!r}")
    return mask


def line_tracking(num_envs: int, **kwargs: Any) -> NativeVectorEnv:
    """``bfr_gym/LineTracking-v2``'s vector entry point."""
    return NativeVectorEnv("bfr_gym.envs.line_tracking:LineTrackingEnv", num_envs, **kwargs)


def random_line(num_envs: int, **kwargs: Any) -> NativeVectorEnv:
    """``bfr_gym/RandomLine-v3``'s vector entry point."""
    return NativeVectorEnv("bfr_gym.envs.random_line:RandomLineEnv", num_envs, **kwargs)


def random_path(num_envs: int, **kwargs: Any) -> NativeVectorEnv:
    """``bfr_gym/RandomPath-v2``'s vector entry point."""
    return NativeVectorEnv("bfr_gym.envs.random_path:RandomPathEnv", num_envs, **kwargs)


__all__ = ["NativeVectorEnv", "line_tracking", "random_line", "random_path"]
