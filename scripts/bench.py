"""Measure the controller's and the environments' speed on this machine, against gymnasium's Pusher-v5.

Every figure comes from one run of this script, so ratios between them are meaningful even on a shared,
noisy machine; absolute numbers are not comparable across machines. Each figure is the median over
repeated batches after a warm-up.

    python scripts/bench.py --out runs/bench            # about 5 minutes on a 2-core machine
    python scripts/bench.py --out /tmp/b --budget 0.2   # a quick smoke run

Writes ``summary.json`` with the keys controller_step_us, kinematics_floor_us, env_steps_per_s ({id: value}),
pusher_v5_steps_per_s, dynamic_steps_per_s (RandomLine on the dynamic plant, in the same rounds) and
dynamic_vector_steps_per_s (its native vector env of 8, in the same rounds),
vec_scaling_2, ppo_steps_per_s and ratio_vs_pusher ({id: value}); and for the native
vector env (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``) vector_steps_per_s ({id: total
steps per second of N = 64 envs (``--vector-n``)}, in the same rounds as the single envs and Pusher),
vector_ratio_vs_pusher ({id: value}), best_vector_n ({id: [N, steps per second]}, from a scan of N, ``--scan``),
reset_ms ({id: median}) and ppo_native_steps_per_s (SB3 PPO on agents/training/sb3_vec.py's NativeVecEnv, in turns with
ppo_steps_per_s). What bounds the single env and SubprocVecEnv: step_parts_us ({id: {step_us, compiled_us,
ceiling_vs_pusher}}: one env.step and the compiled call in it, and the ratio to Pusher if nothing else cost),
pusher_v5_step_us, action_sample_us, and subproc_ceiling_2 (vec_scaling_2 of a stand-in env as costly as a
RandomLine step that computes and sends nothing). The measurements are agents/bench/speed.py's and
agents/bench/parallel.py's.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path

import bfr_gym
from agents.bench import parallel, speed
from agents.common.files import remove_stale_temporaries, write_json
from agents.common.seeds import DEFAULT_ENV_ID

#: Sub-envs of the native vector env in the rounds with the single envs.
VECTOR_N = 64
#: Median reset targets [ms] (issue #25 for the curved paths and the obstacles).
RESET_TARGET_MS = {"RandomLine": 1.0, "RandomPath": 2.0, "ObstacleLine": 2.0}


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
        "--scan",
        type=lambda text: tuple(int(n) for n in text.split(",")),
        default=speed.VECTOR_SCAN,
        metavar="N,N,...",
        help=f"native vector env sizes scanned for the best (default: {','.join(map(str, speed.VECTOR_SCAN))})",
    )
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
    step_us, call_us = speed.controller_step_us(budget / 4)
    progress("kinematics floor")
    floor_us = speed.kinematics_floor_us(budget / 4)
    vector_n = args.vector_n
    progress(f"{', '.join(bfr_gym.ENV_IDS)}, {speed.PUSHER_ID} and the native vector envs of {vector_n}, in turns")
    env_rates = speed.env_steps_per_s(
        [*bfr_gym.ENV_IDS, speed.PUSHER_ID], 2 * (len(bfr_gym.ENV_IDS) + 2) * budget, 5, vector_n, (DEFAULT_ENV_ID,)
    )
    pusher = env_rates.pop(speed.PUSHER_ID)
    dynamic_rate = env_rates.pop(f"{DEFAULT_ENV_ID} dynamic")
    dynamic_vector_rate = env_rates.pop(f"{DEFAULT_ENV_ID} dynamic x{speed.DYNAMIC_VECTOR_N}")
    vector_rates = {env_id: env_rates.pop(f"{env_id} x{vector_n}") for env_id in bfr_gym.NATIVE_VECTOR_IDS}
    ratios = {env_id: rate / pusher for env_id, rate in env_rates.items()}
    vector_ratios = {env_id: rate / pusher for env_id, rate in vector_rates.items()}
    progress("the parts of one step (the compiled call and the rest), in turns with Pusher-v5")
    parts, sample_us = speed.step_parts([*bfr_gym.ENV_IDS, speed.PUSHER_ID], 2 * budget)
    pusher_step_us = parts.pop(speed.PUSHER_ID)["step_us"]
    for part in parts.values():
        part["ceiling_vs_pusher"] = (pusher_step_us + sample_us) / (part["compiled_us"] + sample_us)
    best_n = {}
    for env_id in bfr_gym.NATIVE_VECTOR_IDS:
        progress(f"{env_id} native vector env sizes {args.scan}")
        best_n[env_id] = speed.best_vector_n(env_id, budget, args.scan)
    resets = {}
    for env_id in bfr_gym.ENV_IDS:
        progress(f"{env_id} reset")
        resets[env_id] = speed.reset_ms(env_id, budget / 4)
    progress("1 and 2 worker processes")
    one, two = parallel.vec_steps_per_s(2 * budget)
    ceiling = parallel.parallel_ceiling_2(budget / 4)
    progress("1 and 2 worker processes of a stand-in env as costly as a RandomLine step")
    stand_in = parallel.subproc_ceiling_2(parts[DEFAULT_ENV_ID]["step_us"], 2 * budget)
    progress("PPO training, 1 env and the native vector env in turns")
    ppo, ppo_native = parallel.ppo_steps_per_s(4 * budget)

    summary = {
        "controller_step_us": step_us,
        "kinematics_floor_us": floor_us,
        "env_steps_per_s": env_rates,
        "pusher_v5_steps_per_s": pusher,
        "dynamic_steps_per_s": dynamic_rate,
        "dynamic_vector_steps_per_s": dynamic_vector_rate,
        "vec_scaling_2": two / one,
        "ppo_steps_per_s": ppo,
        "ratio_vs_pusher": ratios,
        "vector_steps_per_s": vector_rates,
        "vector_ratio_vs_pusher": vector_ratios,
        "best_vector_n": {env_id: [n, rate] for env_id, (n, rate) in best_n.items()},
        "reset_ms": resets,
        "ppo_native_steps_per_s": ppo_native,
        "step_parts_us": parts,
        "pusher_v5_step_us": pusher_step_us,
        "action_sample_us": sample_us,
        "subproc_ceiling_2": stand_in,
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
                f"ratio vs Pusher {ratios[i]:.2f} (target >= 1.0); reset {resets[i]:.2f} ms{_reset_target(i)}",
            )
            for i, r in env_rates.items()
        ],
        ("pusher_v5_steps_per_s", f"{pusher:.0f}", "gymnasium Pusher-v5, the yardstick"),
        (
            f"dynamic_steps_per_s {DEFAULT_ENV_ID}",
            f"{dynamic_rate:.0f}",
            f"the dynamic plant (MuJoCo physics, inverse-dynamics servo): ratio vs Pusher {dynamic_rate / pusher:.2f}",
        ),
        (
            f"dynamic_vector_steps_per_s {DEFAULT_ENV_ID}",
            f"{dynamic_vector_rate:.0f}",
            f"its native vector env, N = {speed.DYNAMIC_VECTOR_N}: {dynamic_vector_rate / dynamic_rate:.2f} x the "
            "single dynamic env's rate",
        ),
        *[
            (
                f"step_parts_us {i}",
                f"{p['step_us']:.0f}",
                f"of it the compiled call {p['compiled_us']:.0f}; Pusher's step {pusher_step_us:.0f}, a sampled "
                f"action {sample_us:.0f}: at most {p['ceiling_vs_pusher']:.2f} x Pusher with nothing else",
            )
            for i, p in parts.items()
        ],
        (
            "vec_scaling_2",
            f"{two / one:.2f}",
            f"{one:.0f} -> {two:.0f} steps/s (target >= 1.7); 2 independent busy processes give {ceiling:.2f}, "
            f"a stand-in env as costly with an empty info {stand_in:.2f}",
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
        ("ppo_steps_per_s", f"{ppo:.0f}", "SB3 PPO on RandomLine-v3, 1 env"),
        (
            "ppo_native_steps_per_s",
            f"{ppo_native:.0f}",
            f"the same on the native vector env of {parallel.PPO_NATIVE_ENVS}: {ppo_native / ppo:.2f} x 1 env",
        ),
    ]
    width = max(len(r[0]) for r in rows)
    print()
    for name, value, note in rows:
        print(f"{name:<{width}}  {value:>9}  {note}")
    print(f"\nwrote {args.out / 'summary.json'}")
    return 0


def _reset_target(env_id: str) -> str:
    name = env_id.removeprefix("bfr_gym/").rsplit("-", 1)[0]
    return f" (target <= {RESET_TARGET_MS[name]:g})" if name in RESET_TARGET_MS else ""


if __name__ == "__main__":
    sys.exit(main())
