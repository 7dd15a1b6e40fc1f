"""Measure the controller's and the environments' speed on this machine, against gymnasium's Pusher-v5.

Every figure comes from one run of this script, so ratios between them are meaningful even on a shared,
noisy machine; absolute numbers are not comparable across machines. Each figure is the median over
repeated batches after a warm-up.

    python scripts/bench.py --out runs/bench            # about 5 minutes on a 2-core machine
    python scripts/bench.py --out /tmp/b --budget 0.2   # a quick smoke run

Writes ``summary.json`` with the keys controller_step_us, kinematics_floor_us, env_steps_per_s ({id: value}),
pusher_v5_steps_per_s, vec_scaling_2, ppo_steps_per_s and ratio_vs_pusher ({id: value}); and for the native
vector env (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``) vector_steps_per_s ({id: total
steps per second of N = 64 envs (``--vector-n``)}, in the same rounds as the single envs and Pusher),
vector_ratio_vs_pusher ({id: value}), best_vector_n ({id: [N, steps per second]}, from a scan of N, ``--scan``),
reset_ms ({id: median}) and ppo_native_steps_per_s (SB3 PPO on agents/sb3_vec.py's NativeVecEnv, in turns with
ppo_steps_per_s).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pinocchio as pin

import bfr_gym
from agents.files import remove_stale_temporaries, write_json
from agents.seeds import DEFAULT_ENV_ID
from bfr_gym import case_study

#: Gymnasium's 7-DoF MuJoCo arm, the yardstick.
PUSHER_ID = "Pusher-v5"
#: Sub-envs of the native vector env in the rounds with the single envs, and those scanned for the best.
VECTOR_N = 64
VECTOR_SCAN = (8, 16, 32, 64, 128, 256)
#: Envs of the native vector env that PPO trains on (its rollout as long as the 1-env run's).
PPO_NATIVE_ENVS = 8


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

    def __init__(self, env_id: str, seed: int = 0) -> None:
        self.env = gym.make(env_id)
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
    """The native vector env of ``num_envs`` envs of ``env_id``, stepped with random actions (autoreset)."""

    def __init__(self, env_id: str, num_envs: int, seed: int = 0) -> None:
        self.env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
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
    env_ids: list[str], budget_s: float, rounds: int = 5, vector_n: int | None = None
) -> dict[str, float]:
    """Steps per second through ``gym.make`` with random actions, resets included, for each of ``env_ids``:
    the median over ``rounds`` rounds in which the ids take turns, so that a change of the machine's speed
    during the run affects them alike (this machine is shared). With ``vector_n``, the native vector env of
    ``vector_n`` envs of each bfr_gym id takes its turns too, under the key ``"<id> xN"``."""
    steppers: dict[str, _RandomStepper | _VectorStepper] = {env_id: _RandomStepper(env_id) for env_id in env_ids}
    if vector_n is not None:
        for env_id in env_ids:
            if env_id.startswith("bfr_gym/"):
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


def _make_random_line() -> gym.Env[Any, Any]:
    import bfr_gym  # noqa: F401  (worker processes register the ids on import)

    return gym.make(DEFAULT_ENV_ID)


def _busy_work(seconds: float) -> int:
    """Pure-Python work for ``seconds``: how many loop rounds fit (the machine's own parallelism)."""
    rounds, end = 0, time.perf_counter() + seconds
    while time.perf_counter() < end:
        sum(i * i for i in range(200))
        rounds += 1
    return rounds


def parallel_ceiling_2(budget_s: float) -> float:
    """Work done by 2 independent busy processes over 1: the most any 2-process scheme can gain here."""
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    with context.Pool(2) as pool:
        pool.map(_busy_work, [0.1, 0.1])  # start both workers
        one = pool.apply(_busy_work, (budget_s,))
        two = sum(pool.map(_busy_work, [budget_s, budget_s]))
    return two / one


def vec_steps_per_s(budget_s: float, rounds: int = 5) -> tuple[float, float]:
    """Total steps per second of 1 and of 2 SubprocVecEnv worker processes on RandomLine-v2 (random actions,
    resets included): medians over ``rounds`` rounds in which the two take turns."""
    from stable_baselines3.common.vec_env import SubprocVecEnv

    rng = np.random.default_rng(0)
    vec_envs = [SubprocVecEnv([_make_random_line for _ in range(workers)]) for workers in (1, 2)]
    samples: list[list[float]] = [[], []]
    try:
        for envs in vec_envs:
            envs.seed(0)
            envs.reset()
            for _ in range(20):  # warm-up
                envs.step(np.zeros((envs.num_envs, 7), dtype=np.float32))
        for _ in range(rounds):
            for envs, rates in zip(vec_envs, samples, strict=True):
                steps, start = 0, time.perf_counter()
                while steps == 0 or time.perf_counter() - start < budget_s / rounds / 2:
                    for _ in range(50):
                        envs.step(rng.uniform(-1, 1, size=(envs.num_envs, 7)).astype(np.float32))
                    steps += 50 * envs.num_envs
                rates.append(steps / (time.perf_counter() - start))
    finally:
        for envs in vec_envs:
            envs.close()
    return statistics.median(samples[0]), statistics.median(samples[1])


def ppo_steps_per_s(budget_s: float, rounds: int = 2) -> tuple[float, float]:
    """stable-baselines3 PPO (the training script's defaults, rollouts of 256 steps, minibatches of 64) learning
    steps per second on RandomLine-v2: ``(one env in DummyVecEnv, PPO_NATIVE_ENVS envs in the native vector env)``,
    medians over ``rounds`` rounds in which the two take turns."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.ppo import PPOConfig, make_model
    from agents.sb3_vec import NativeVecEnv

    models = [
        make_model(DummyVecEnv([_make_random_line]), PPOConfig(n_steps=256, batch_size=64), seed=0, device="cpu"),
        make_model(
            NativeVecEnv(DEFAULT_ENV_ID, PPO_NATIVE_ENVS),
            PPOConfig(n_steps=256 // PPO_NATIVE_ENVS, batch_size=64),
            seed=0,
            device="cpu",
        ),
    ]
    samples: list[list[float]] = [[], []]
    for model in models:
        model.learn(256)  # warm-up: first rollout and update
    for _ in range(rounds):
        for model, rates in zip(models, samples, strict=True):
            steps, start = 0, time.perf_counter()
            while steps == 0 or time.perf_counter() - start < budget_s / rounds / 2:
                model.learn(256, reset_num_timesteps=False)
                steps += 256
            rates.append(steps / (time.perf_counter() - start))
    for model in models:
        env = model.get_env()
        if env is not None:
            env.close()
    return statistics.median(samples[0]), statistics.median(samples[1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("runs/bench"), help="folder for summary.json")
    parser.add_argument(
        "--budget", type=float, default=8.0, help="seconds of measurement per figure (default 8; whole run ~10x)"
    )
    parser.add_argument(
        "--vector-n",
        type=int,
        default=VECTOR_N,
        metavar="N",
        help="sub-envs of the native vector env in the rounds with Pusher (default: %(default)s)",
    )
    parser.add_argument(
        "--scan", type=lambda text: tuple(int(n) for n in text.split(",")), default=VECTOR_SCAN, metavar="N,N,...",
        help=f"native vector env sizes scanned for the best (default: {','.join(map(str, VECTOR_SCAN))})",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.budget <= 0:
        parser.error("--budget must be positive")
    if args.vector_n < 1 or not args.scan or min(args.scan) < 1:
        parser.error("--vector-n and the sizes of --scan must be >= 1")
    args.out.mkdir(parents=True, exist_ok=True)
    for leftover in remove_stale_temporaries(args.out):
        print(leftover, flush=True)
    budget = args.budget
    machine = platform.processor() or platform.machine()
    print(f"machine: {machine}, {os.cpu_count()} cores, Python {sys.version.split()[0]}")

    def progress(name: str) -> None:
        print(f"  measuring {name} ...", flush=True)

    progress("controller step")
    step_us, call_us = controller_step_us(budget / 4)
    progress("kinematics floor")
    floor_us = kinematics_floor_us(budget / 4)
    vector_n = args.vector_n
    progress(f"{', '.join(bfr_gym.ENV_IDS)}, {PUSHER_ID} and the native vector envs of {vector_n}, in turns")
    env_rates = env_steps_per_s([*bfr_gym.ENV_IDS, PUSHER_ID], 2 * (len(bfr_gym.ENV_IDS) + 1) * budget, 5, vector_n)
    pusher = env_rates.pop(PUSHER_ID)
    vector_rates = {env_id: env_rates.pop(f"{env_id} x{vector_n}") for env_id in bfr_gym.ENV_IDS}
    ratios = {env_id: rate / pusher for env_id, rate in env_rates.items()}
    vector_ratios = {env_id: rate / pusher for env_id, rate in vector_rates.items()}
    best_n = {}
    for env_id in bfr_gym.ENV_IDS:
        progress(f"{env_id} native vector env sizes {args.scan}")
        best_n[env_id] = best_vector_n(env_id, budget, args.scan)
    resets = {}
    for env_id in bfr_gym.ENV_IDS:
        progress(f"{env_id} reset")
        resets[env_id] = reset_ms(env_id, budget / 4)
    progress("1 and 2 worker processes")
    one, two = vec_steps_per_s(2 * budget)
    ceiling = parallel_ceiling_2(budget / 4)
    progress("PPO training, 1 env and the native vector env in turns")
    ppo, ppo_native = ppo_steps_per_s(4 * budget)

    summary = {
        "controller_step_us": step_us,
        "kinematics_floor_us": floor_us,
        "env_steps_per_s": env_rates,
        "pusher_v5_steps_per_s": pusher,
        "vec_scaling_2": two / one,
        "ppo_steps_per_s": ppo,
        "ratio_vs_pusher": ratios,
        "vector_steps_per_s": vector_rates,
        "vector_ratio_vs_pusher": vector_ratios,
        "best_vector_n": {env_id: [n, rate] for env_id, (n, rate) in best_n.items()},
        "reset_ms": resets,
        "ppo_native_steps_per_s": ppo_native,
    }
    write_json(args.out / "summary.json", summary)

    rows = [
        (
            "controller_step_us",
            f"{step_us:.1f}",
            f"in the compiled loop; target <= 3 x floor = {3 * floor_us:.1f}; one Python call {call_us:.1f}",
        ),
        ("kinematics_floor_us", f"{floor_us:.2f}", "pinocchio FK + TCP Jacobian"),
        *[
            (
                f"env_steps_per_s {i}",
                f"{r:.0f}",
                f"ratio vs Pusher {ratios[i]:.2f} (target >= 1.0); reset {resets[i]:.2f} ms",
            )
            for i, r in env_rates.items()
        ],
        ("pusher_v5_steps_per_s", f"{pusher:.0f}", "gymnasium Pusher-v5, the yardstick"),
        (
            "vec_scaling_2",
            f"{two / one:.2f}",
            f"{one:.0f} -> {two:.0f} steps/s (target >= 1.7); 2 independent busy processes give {ceiling:.2f}",
        ),
        *[
            (
                f"vector_steps_per_s {i}",
                f"{r:.0f}",
                f"N = {vector_n}: ratio vs Pusher {vector_ratios[i]:.2f}; best N {best_n[i][0]} "
                f"({best_n[i][1]:.0f}, ratio {best_n[i][1] / pusher:.2f})",
            )
            for i, r in vector_rates.items()
        ],
        ("ppo_steps_per_s", f"{ppo:.0f}", "SB3 PPO on RandomLine-v2, 1 env"),
        (
            "ppo_native_steps_per_s",
            f"{ppo_native:.0f}",
            f"the same on the native vector env of {PPO_NATIVE_ENVS}: {ppo_native / ppo:.2f} x 1 env",
        ),
    ]
    width = max(len(r[0]) for r in rows)
    print()
    for name, value, note in rows:
        print(f"{name:<{width}}  {value:>9}  {note}")
    print(f"\nwrote {args.out / 'summary.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
