"""Speed measurements of the controller and the environments, for ``scripts/bench.py``.

Each function measures one figure on this machine and returns it; the script runs them in one process, so
their ratios are comparable. Rates are medians over rounds in which the compared things take turns, because a
shared machine's speed changes within minutes. Nothing here asserts a speed.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pinocchio as pin

import bfr_gym
from bfr_gym import case_study

#: Gymnasium's 7-DoF MuJoCo arm, the yardstick.
PUSHER_ID = "Pusher-v5"
#: Sub-envs of the native vector env scanned for the best.
VECTOR_SCAN = (8, 16, 32, 64, 128, 256)
#: Sub-envs of the dynamic plant's native vector env: its step costs N single dynamic steps, so a small N keeps
#: its turns as short as the others'.
DYNAMIC_VECTOR_N = 8


def median_call_us(function: Callable[[], object], budget_s: float, batch: int = 200) -> float:
    """Median time of one call [us] over batches of ``batch`` calls filling ``budget_s`` seconds."""
    for _ in range(batch):  # warm-up (and numba compilation on a first run)
        function()
    samples: list[float] = []
    end = time.perf_counter() + budget_s
    while time.perf_counter() < end or len(samples) < 3:
        start = time.perf_counter()
        for _ in range(batch):
            function()
        samples.append((time.perf_counter() - start) / batch * 1e6)
    return statistics.median(samples)


def controller_step_us(budget_s: float) -> tuple[float, float]:
    """One full control step (kinematics, eqs. 5-12, limits, the exact check of the next pose) mid-path in
    the paper's ry case, with ``qdot_n`` held: ``(in the compiled loop, one Python call)`` [us].

    The first is the median over runs of 20 steps of the env's control loop
    (:func:`bfr_gym.control.loop.advance_kinematic`) divided by 20: the cost a 1 kHz loop pays per step. The
    second is one ``BoundedRedundancyController.compute`` call from Python (argument checks and the
    ``ControlStep`` included).
    """
    from bfr_gym.control import loop

    setup = case_study.build("ry")
    controller = setup.controller
    t, qdot_n = 1.0, np.full(7, 0.5)
    first_step, steps = round(t / controller.dt), 20
    inputs = controller.inputs_for(0, first_step + steps + 1)
    # The state the loop reaches at t (a start configuration would be off the path there, and stop at once).
    q, _, done = loop.advance_kinematic(setup.q0, 0, qdot_n, first_step, 1e-5, inputs)[:3]
    if done != first_step:
        raise RuntimeError(f"the ry case stopped after {done} of {first_step} control steps")

    def run() -> object:
        result = loop.advance_kinematic(q, first_step, qdot_n, steps, 1e-5, inputs)
        if result[2] != steps:  # a measurement of fewer steps than it divides by would be no measurement
            raise RuntimeError(f"the measured loop stopped after {result[2]} of {steps} steps")
        return result

    in_loop = median_call_us(run, budget_s, batch=20) / steps
    call = median_call_us(lambda: controller.compute(q, t, qdot_n), budget_s)
    return in_loop, call


def kinematics_floor_us(budget_s: float) -> float:
    """pinocchio forward kinematics and the TCP Jacobian, one call, reading the pose [us]."""
    kinematics = case_study.build("ry").controller.kinematics
    model, data = kinematics.model, kinematics.data
    frame = model.getFrameId("tcp")
    q = np.random.default_rng(0).uniform(-1.0, 1.0, 7)
    local_world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def floor() -> object:
        jacobian = pin.computeFrameJacobian(model, data, q, frame, local_world)
        placement = data.oMf[frame]
        return jacobian, placement.translation, placement.rotation

    return median_call_us(floor, budget_s, batch=500)


def reset_ms(env_id: str, budget_s: float) -> float:
    """Median time of one ``reset`` with a new seed [ms]."""
    env = gym.make(env_id)
    seeds = iter(range(10**6))
    result = median_call_us(lambda: env.reset(seed=next(seeds)), budget_s, batch=5) / 1e3
    env.close()
    return result


class _RandomStepper:
    """One env from ``gym.make``, stepped with random actions (resets included)."""

    def __init__(self, env_id: str, seed: int = 0, **kwargs: Any) -> None:
        self.env = gym.make(env_id, **kwargs)
        self.env.reset(seed=seed)
        self.env.action_space.seed(seed)
        self.rate(0.0)  # warm-up

    def rate(self, seconds: float) -> float:
        """Steps per second over batches of 50 steps filling ``seconds``: total steps over total time, so
        that the resets (every 100 steps or so) count at their real frequency."""
        env, steps, start = self.env, 0, time.perf_counter()
        while steps == 0 or time.perf_counter() - start < seconds:
            for _ in range(50):
                _, _, terminated, truncated, _ = env.step(env.action_space.sample())
                if terminated or truncated:
                    env.reset()
            steps += 50
        return steps / (time.perf_counter() - start)


class _VectorStepper:
    """The native vector env of ``num_envs`` envs of ``env_id`` (the env's ``kwargs``), stepped with random actions
    (autoreset)."""

    def __init__(self, env_id: str, num_envs: int, seed: int = 0, **kwargs: Any) -> None:
        self.env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
        self.env.reset(seed=seed)
        self._rng = np.random.default_rng(seed)
        self.rate(0.0)  # warm-up

    def rate(self, seconds: float) -> float:
        """Total steps of all envs per second over batches of 10 vector steps filling ``seconds``."""
        env, steps, start = self.env, 0, time.perf_counter()
        shape = (env.num_envs, 7)
        while steps == 0 or time.perf_counter() - start < seconds:
            for _ in range(10):
                env.step(self._rng.uniform(-1.0, 1.0, size=shape).astype(np.float32))
            steps += 10 * env.num_envs
        return steps / (time.perf_counter() - start)


def env_steps_per_s(
    env_ids: list[str],
    budget_s: float,
    rounds: int = 5,
    vector_n: int | None = None,
    dynamic_ids: tuple[str, ...] = (),
    dynamic_vector_n: int = DYNAMIC_VECTOR_N,
) -> dict[str, float]:
    """Steps per second through ``gym.make`` with random actions, resets included, for each of ``env_ids``:
    the median over ``rounds`` rounds in which the ids take turns, so that a change of the machine's speed
    during the run affects them alike (this machine is shared). With ``vector_n``, the native vector env of
    ``vector_n`` envs of each bfr_gym id that has one (``bfr_gym.NATIVE_VECTOR_IDS``) takes its turns too, under
    the key ``"<id> xN"``; each of ``dynamic_ids`` on the dynamic plant under ``"<id> dynamic"``, and its native
    vector env of ``dynamic_vector_n`` envs under ``"<id> dynamic xN"``."""
    steppers: dict[str, _RandomStepper | _VectorStepper] = {env_id: _RandomStepper(env_id) for env_id in env_ids}
    for env_id in dynamic_ids:
        steppers[f"{env_id} dynamic"] = _RandomStepper(env_id, plant="dynamic")
        steppers[f"{env_id} dynamic x{dynamic_vector_n}"] = _VectorStepper(env_id, dynamic_vector_n, plant="dynamic")
    if vector_n is not None:
        for env_id in env_ids:
            if env_id in bfr_gym.NATIVE_VECTOR_IDS:
                steppers[f"{env_id} x{vector_n}"] = _VectorStepper(env_id, vector_n)
    samples: dict[str, list[float]] = {name: [] for name in steppers}
    for _ in range(rounds):
        for name, stepper in steppers.items():
            samples[name].append(stepper.rate(budget_s / rounds / len(steppers)))
    for stepper in steppers.values():
        stepper.env.close()
    return {name: statistics.median(values) for name, values in samples.items()}


def best_vector_n(env_id: str, budget_s: float, sizes: tuple[int, ...] = VECTOR_SCAN) -> tuple[int, float]:
    """The native vector env's size with the most steps per second among ``sizes``, and that rate: each size in
    turn over 2 rounds, the better round of each counted."""
    steppers = {n: _VectorStepper(env_id, n) for n in sizes}
    rates = {n: 0.0 for n in sizes}
    for _ in range(2):
        for n, stepper in steppers.items():
            rates[n] = max(rates[n], stepper.rate(budget_s / 2 / len(sizes)))
    for stepper in steppers.values():
        stepper.env.close()
    best = max(rates, key=lambda n: rates[n])
    return best, rates[best]


class _Timed:
    """A callable that adds the time spent in ``inner`` to ``seconds``."""

    def __init__(self, inner: Callable[..., Any]) -> None:
        self.inner, self.seconds = inner, 0.0

    def __call__(self, *args: Any) -> Any:
        start = time.perf_counter()
        result = self.inner(*args)
        self.seconds += time.perf_counter() - start
        return result


class _PartsStepper(_RandomStepper):
    """:class:`_RandomStepper`'s env stepped with pre-drawn random actions; for a bfr_gym id, the time inside the
    kinematic plant's compiled call is counted apart (its ``_advance``, wrapped)."""

    def __init__(self, env_id: str, seed: int = 0) -> None:
        super().__init__(env_id, seed)  # made, seeded and warmed up
        plant = getattr(self.env.unwrapped, "plant", None)
        self.compiled: _Timed | None = None
        if plant is not None:
            self.compiled = plant._advance = _Timed(plant._advance)
        self.actions = [self.env.action_space.sample() for _ in range(50)]
        self.step_s, self.steps = 0.0, 0

    def run(self, seconds: float) -> None:
        """Step for ``seconds`` (at least 50 steps), timing ``env.step`` alone (not the resets)."""
        env, end = self.env, time.perf_counter() + seconds
        while True:
            for action in self.actions:
                start = time.perf_counter()
                _, _, terminated, truncated, _ = env.step(action)
                self.step_s += time.perf_counter() - start
                if terminated or truncated:
                    env.reset()
            self.steps += len(self.actions)
            if time.perf_counter() >= end:
                return


def step_parts(env_ids: list[str], budget_s: float, rounds: int = 5) -> tuple[dict[str, dict[str, float]], float]:
    """What one ``env.step`` costs, in rounds in which ``env_ids`` (with Pusher-v5 among them) take turns:
    ``({id: {"step_us", "compiled_us"}}, action_sample_us)`` [us per step]. ``compiled_us`` is the time in
    the kinematic plant's compiled call (the control loop and the measurement) and is absent for other envs;
    ``action_sample_us`` is one ``action_space.sample()`` of the first id (the Box(-1, 1, (7,)) that every
    compared env has), which ``env_steps_per_s`` pays on every step.

    With these, ``(pusher step + sample) / (compiled + sample)`` bounds a bfr_gym env's ratio to Pusher-v5 in
    ``env_steps_per_s`` if all of its step but the compiled call cost nothing."""
    steppers = {env_id: _PartsStepper(env_id) for env_id in env_ids}
    for _ in range(rounds):
        for stepper in steppers.values():
            stepper.run(budget_s / rounds / len(steppers))
    space = steppers[env_ids[0]].env.action_space
    sample_us = median_call_us(space.sample, budget_s / 10)
    parts: dict[str, dict[str, float]] = {}
    for env_id, stepper in steppers.items():
        parts[env_id] = {"step_us": stepper.step_s / stepper.steps * 1e6}
        if stepper.compiled is not None:
            parts[env_id]["compiled_us"] = stepper.compiled.seconds / stepper.steps * 1e6
        stepper.env.close()
    return parts, sample_us
