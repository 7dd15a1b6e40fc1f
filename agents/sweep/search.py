"""A sweep over PPO hyper-parameters and training seeds, without Ray: the search space, what the trials' run
folders say, per configuration the validation success over seeds with its 95 % interval, the best
configuration and the report. ``scripts/sweep.py`` runs the trials on Ray (:mod:`agents.sweep.trial`).

Seeds keep their roles (:mod:`agents.common.seeds`): the configuration is chosen on validation tasks only; the
held-out tasks evaluate the chosen one and nothing else.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.common import seeds as seed_ranges
from agents.evaluation.statistics import Interval, mean_interval
from agents.training.ppo_config import PPOConfig
from bfr_gym.errors import ConfigurationError


@dataclass(frozen=True)
class Space:
    """PPOConfig field -> the values to try (the configurations are all combinations, in order), and the
    training seeds every configuration runs with."""

    grid: dict[str, list[Any]]
    seeds: tuple[int, ...]

    def configurations(self) -> list[dict[str, Any]]:
        names = list(self.grid)
        return [dict(zip(names, values, strict=True)) for values in itertools.product(*self.grid.values())]

    def as_dict(self) -> dict[str, Any]:
        return {"grid": self.grid, "seeds": list(self.seeds)}


def read_space_file(path: Path) -> dict[str, Any]:
    """A space file: JSON, or YAML for ``.yaml`` / ``.yml``, holding ``grid`` and/or ``seeds``."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigurationError(f"cannot read the space file {path}: {exc}") from exc
    is_yaml = path.suffix in (".yaml", ".yml")
    try:
        if is_yaml:
            import yaml  # type: ignore[import-untyped]  # comes with ray[tune]

            value = yaml.safe_load(text)
        else:
            value = json.loads(text)
    except Exception as exc:  # json.JSONDecodeError, yaml.YAMLError
        raise ConfigurationError(f"{path} is not valid {'YAML' if is_yaml else 'JSON'}: {exc}") from exc
    if not isinstance(value, dict) or not set(value) <= {"grid", "seeds"}:
        raise ConfigurationError(f"{path} must hold a mapping with the keys 'grid' and/or 'seeds', got {value!r}")
    return value


def make_space(grid: Any, seeds: Any, n_envs: int) -> Space:
    """Check a space given as parsed JSON/YAML: every combination must be a valid :class:`PPOConfig` and
    every seed a training seed; raise :class:`ConfigurationError` saying what is wrong."""
    if not isinstance(grid, dict) or not all(isinstance(v, list) and v for v in grid.values()):
        raise ConfigurationError(
            f'the grid maps PPOConfig fields to non-empty lists of values, e.g. {{"learning_rate": [1e-4, 3e-4]}}; '
            f"got {grid!r}"
        )
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
        or len(set(seeds)) != len(seeds)
    ):
        raise ConfigurationError(f"seeds must be a non-empty list of distinct integers, got {seeds!r}")
    space = Space({str(k): list(v) for k, v in grid.items()}, tuple(seeds))
    for values in space.configurations():
        PPOConfig().with_overrides(values)  # unknown fields and bad values fail here, before any trial
    for seed in space.seeds:
        seed_ranges.check_training_seed(seed, n_envs)
    ordered = sorted(space.seeds)
    for a, b in itertools.pairwise(ordered):
        if b - a < n_envs:
            raise ConfigurationError(
                f"seeds {a} and {b} would share training envs (env i of seed s gets seed s + i, {n_envs} envs): "
                f"space the seeds at least --n-envs apart"
            )
    return space


def trial_name(config: int, seed: int) -> str:
    """The run folder of configuration ``config`` (its index in the space) with training seed ``seed``."""
    return f"config{config}_seed{seed}"


@dataclass(frozen=True)
class TrialResult:
    """One training run, as its ``summary.json`` (scripts/train.py) records it.

    ``config_index`` is the configuration's index in the space (Tune's results have a ``config`` of their own).
    ``validation_success`` and ``validation_margin`` are those of the run's ``best_model.zip`` (the best of
    its periodic evaluations on the validation tasks); ``final_success`` is the last evaluation's.
    """

    config_index: int
    seed: int
    validation_success: float
    validation_margin: float
    final_success: float | None
    timesteps: int
    wall_time_s: float
    run: str


def read_trial(run: Path, config: int, seed: int) -> TrialResult:
    """The result in ``run/summary.json``; raises :class:`ConfigurationError` if the run did not complete."""
    path = run / "summary.json"
    try:
        summary = json.loads(path.read_text())
        best = summary["best_eval"]
        interrupted = bool(summary["interrupted"])
        if interrupted or not isinstance(best, dict):
            raise ConfigurationError(
                f"{path}: the run was interrupted or never evaluated on the validation tasks "
                f"(interrupted {interrupted}, best_eval {best!r})"
            )
        return TrialResult(
            config,
            seed,
            float(best["success_rate"]),
            float(best["mean_joint_margin"]),
            None if summary.get("final_eval_success_rate") is None else float(summary["final_eval_success_rate"]),
            int(summary["timesteps"]),
            float(summary["wall_time_s"]),
            str(run),
        )
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigurationError(f"{path} is not a complete scripts/train.py summary: {exc!r}") from exc


@dataclass(frozen=True)
class ConfigResult:
    """A configuration's trials: validation success per seed and its mean with a 95 % Student-t interval
    over the seeds (``None`` with fewer than 2 seeds done)."""

    index: int
    hyperparams: dict[str, Any]
    trials: tuple[TrialResult, ...]
    planned_seeds: tuple[int, ...]

    @property
    def complete(self) -> bool:
        return {t.seed for t in self.trials} == set(self.planned_seeds)

    @property
    def success(self) -> Interval | None:
        return mean_interval([t.validation_success for t in self.trials], 0.0, 1.0)

    @property
    def mean_success(self) -> float | None:
        return sum(t.validation_success for t in self.trials) / len(self.trials) if self.trials else None

    @property
    def mean_margin(self) -> float | None:
        return sum(t.validation_margin for t in self.trials) / len(self.trials) if self.trials else None

    def as_dict(self) -> dict[str, Any]:
        interval = self.success
        return {
            "config": self.index,
            "hyperparams": self.hyperparams,
            "seeds_done": [t.seed for t in self.trials],
            "complete": self.complete,
            "validation_success_mean": self.mean_success,
            "validation_success_ci95": None if interval is None else [interval.low, interval.high],
            "validation_margin_mean": self.mean_margin,
            "trials": [t.__dict__ for t in self.trials],
        }


def group(space: Space, results: list[TrialResult]) -> list[ConfigResult]:
    """The results per configuration of ``space``, seeds in the space's order."""
    order = {seed: k for k, seed in enumerate(space.seeds)}
    return [
        ConfigResult(
            index,
            values,
            tuple(sorted((r for r in results if r.config_index == index), key=lambda r: order.get(r.seed, len(order)))),
            space.seeds,
        )
        for index, values in enumerate(space.configurations())
    ]


def best_config(configs: list[ConfigResult]) -> ConfigResult | None:
    """The complete configuration with the highest mean validation success (ties: higher mean joint margin,
    then the earlier one); ``None`` while none is complete."""
    complete = [c for c in configs if c.complete and c.trials]
    if not complete:
        return None
    return max(complete, key=lambda c: (c.mean_success or 0.0, c.mean_margin or 0.0, -c.index))


def held_out_row(summary: dict[str, Any], seed: int, model: str) -> dict[str, Any]:
    """One seed's held-out evaluation (scripts/evaluate.py's summary.json) of the chosen configuration: the
    learned policy's figures, and the eq. 13 baseline's where that evaluation ran it."""
    keys = ("success_rate", "success_ci_low", "success_ci_high", "mean_joint_margin")
    policies = summary["policies"]
    row: dict[str, Any] = {"seed": seed, "model": model, "episodes": summary["episodes"]}
    for name in ("ppo", "baseline"):
        if name in policies:
            row[name] = {k: policies[name][k] for k in keys}
    return row


def held_out_mean(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The learned policy's held-out success over the chosen configuration's seeds: mean and 95 % interval
    (None with one seed), or None without held-out rows."""
    rates = [row["ppo"]["success_rate"] for row in rows]
    if not rates:
        return None
    interval = mean_interval(rates, 0.0, 1.0)
    return {
        "success_mean": sum(rates) / len(rates),
        "success_ci95": None if interval is None else [interval.low, interval.high],
    }


def _interval(value: Interval | None, mean: float | None) -> str:
    if value is not None:
        return str(value)
    return "–" if mean is None else f"{mean:.3f} (one seed: no interval)"


def sweep_markdown(
    settings: dict[str, Any], configs: list[ConfigResult], best: ConfigResult | None, held_out: list[dict[str, Any]]
) -> str:
    """``sweep.md``: the table per configuration, the choice and the chosen one's held-out evaluation."""
    defaults = PPOConfig().as_dict()
    when = f"every {settings['eval_every']:,} steps" if settings["eval_every"] else "at the end"
    lines = [
        f"# Sweep: {settings['env']}, {len(configs)} configuration(s) × {len(settings['seeds'])} seed(s)",
        "",
        f"Each trial: `scripts/train.py` with {settings['timesteps']:,} steps, {settings['n_envs']} env(s), "
        f"validation on {settings['eval_episodes']} fixed tasks (seeds from {seed_ranges.VALIDATION_SEED_START:,}) "
        f"{when}. A trial's validation success is its `best_model.zip`'s (the best "
        "of its evaluations); the interval is Student's t over the seeds (95 %).",
        "",
        "| config | hyper-parameters (others: PPOConfig defaults) | seeds done | validation success, mean [95 % CI] "
        "| per seed | mean joint margin |",
        "|---:|---|---|---:|---|---:|",
    ]
    for c in configs:
        changed = ", ".join(
            f"{k}={v!r}" + (" (default)" if defaults.get(k) == v else "") for k, v in c.hyperparams.items()
        )
        per_seed = ", ".join(f"{t.seed}: {t.validation_success:.3f}" for t in c.trials) or "–"
        margin = "–" if c.mean_margin is None else f"{c.mean_margin:.3f}"
        mark = "**" if best is not None and c.index == best.index else ""
        lines.append(
            f"| {mark}{c.index}{mark} | {changed or 'defaults'} | {len(c.trials)}/{len(c.planned_seeds)} | "
            f"{_interval(c.success, c.mean_success)} | {per_seed} | {margin} |"
        )
    lines.append("")
    if best is None:
        done, total = sum(len(c.trials) for c in configs), sum(len(c.planned_seeds) for c in configs)
        lines.append(
            f"{done} of {total} trials finished: no choice yet and no held-out evaluation (`--resume` continues)."
        )
        return "\n".join(lines) + "\n"
    lines.append(
        f"**Best configuration: {best.index}** (highest mean validation success, ties broken by the mean joint "
        f"margin): {json.dumps(best.hyperparams)}."
    )
    if held_out:
        lines += [
            "",
            f"## Held-out evaluation of configuration {best.index}",
            "",
            f"`scripts/evaluate.py` on {held_out[0]['episodes']} held-out tasks (seeds from "
            f"{seed_ranges.TEST_SEED_START:,}), each seed's `best_model.zip`; used for this report only, not for "
            "the choice.",
            "",
            "| training seed | PPO success [95 % CI] | PPO mean joint margin |",
            "|---:|---:|---:|",
        ]
        for row in held_out:
            ppo = row["ppo"]
            lines.append(
                f"| {row['seed']} | {ppo['success_rate']:.3f} [{ppo['success_ci_low']:.3f}, "
                f"{ppo['success_ci_high']:.3f}] | {ppo['mean_joint_margin']:.3f} |"
            )
        rates = [row["ppo"]["success_rate"] for row in held_out]
        overall = mean_interval(rates, 0.0, 1.0)
        lines += ["", f"Mean over seeds: {_interval(overall, sum(rates) / len(rates))}."]
        baseline = next((row["baseline"] for row in held_out if "baseline" in row), None)
        if baseline is not None:
            lines.append(
                f"The eq. 13 baseline on the same tasks: {baseline['success_rate']:.3f} "
                f"[{baseline['success_ci_low']:.3f}, {baseline['success_ci_high']:.3f}], mean joint margin "
                f"{baseline['mean_joint_margin']:.3f}."
            )
    else:
        lines.append("\nNo held-out evaluation (`--test-episodes 0`, or it was interrupted: `--resume` runs it).")
    return "\n".join(lines) + "\n"
