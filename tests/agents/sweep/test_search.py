"""The sweep's space, its reading of run folders, the choice of configuration and the report (no Ray)."""

import json

import pytest

from agents.sweep.search import (
    TrialResult,
    best_config,
    group,
    held_out_mean,
    held_out_row,
    make_space,
    read_space_file,
    read_trial,
    sweep_markdown,
)
from bfr_gym.errors import ConfigurationError

SETTINGS = {"env": "bfr_gym/RandomLine-v3", "seeds": [0, 10, 20], "timesteps": 1000, "n_envs": 1}
SETTINGS.update(eval_every=500, eval_episodes=50)


def test_configurations_are_every_combination_in_order():
    space = make_space({"learning_rate": [1e-4, 3e-4], "n_epochs": [5, 10]}, [0, 10], n_envs=2)
    assert space.configurations() == [
        {"learning_rate": 1e-4, "n_epochs": 5},
        {"learning_rate": 1e-4, "n_epochs": 10},
        {"learning_rate": 3e-4, "n_epochs": 5},
        {"learning_rate": 3e-4, "n_epochs": 10},
    ]
    assert make_space({}, [0], n_envs=1).configurations() == [{}]


@pytest.mark.parametrize(
    ("grid", "seeds", "n_envs", "message"),
    [
        ({"learning_rat": [1e-4]}, [0], 1, "accepted are"),
        ({"n_steps": [0]}, [0], 1, "n_steps must be >= 1"),
        ({"n_steps": 512}, [0], 1, "non-empty lists"),
        ({"n_steps": []}, [0], 1, "non-empty lists"),
        ({}, [0, 1], 2, "would share training envs"),
        ({}, [999_999], 2, "training seeds must satisfy"),
        ({}, [-1], 1, "training seeds must satisfy"),
        ({}, [], 1, "non-empty list of distinct integers"),
        ({}, [0, 0], 1, "distinct"),
        ({}, [True], 1, "integers"),
    ],
)
def test_a_bad_space_is_refused_with_a_reason(grid, seeds, n_envs, message):
    with pytest.raises(ConfigurationError, match=message):
        make_space(grid, seeds, n_envs)


def test_space_files_in_json_and_yaml(tmp_path):
    (tmp_path / "space.json").write_text('{"grid": {"n_steps": [512, 1024]}, "seeds": [0, 10]}')
    (tmp_path / "space.yaml").write_text("grid:\n  n_steps: [512, 1024]\nseeds: [0, 10]\n")
    assert read_space_file(tmp_path / "space.json") == read_space_file(tmp_path / "space.yaml")
    (tmp_path / "bad.yml").write_text("grid: [unclosed\n")
    with pytest.raises(ConfigurationError, match="not valid YAML"):
        read_space_file(tmp_path / "bad.yml")
    (tmp_path / "other.json").write_text('{"grids": {}}')
    with pytest.raises(ConfigurationError, match="'grid' and/or 'seeds'"):
        read_space_file(tmp_path / "other.json")
    with pytest.raises(ConfigurationError, match="cannot read"):
        read_space_file(tmp_path / "missing.json")


def write_summary(run, **changes):
    summary = {
        "timesteps": 1024, "wall_time_s": 12.5, "final_eval_success_rate": 0.5, "interrupted": False,
        "best_eval": {"success_rate": 0.75, "mean_joint_margin": 0.2, "timesteps": 512},
    }  # fmt: skip
    run.mkdir(parents=True, exist_ok=True)
    (run / "summary.json").write_text(json.dumps(summary | changes))


def test_a_trial_is_read_from_its_run_folder(tmp_path):
    write_summary(tmp_path / "ok")
    result = read_trial(tmp_path / "ok", 1, 10)
    assert (result.config_index, result.seed, result.validation_success, result.final_success) == (1, 10, 0.75, 0.5)
    write_summary(tmp_path / "stopped", interrupted=True)
    with pytest.raises(ConfigurationError, match="interrupted"):
        read_trial(tmp_path / "stopped", 0, 0)
    with pytest.raises(ConfigurationError, match="not a complete"):
        read_trial(tmp_path / "none", 0, 0)


def trial(config, seed, success, margin=0.2):
    return TrialResult(config, seed, success, margin, None, 1000, 1.0, f"runs/config{config}_seed{seed}")


def test_the_best_configuration_has_the_highest_mean_over_all_its_seeds():
    space = make_space({"learning_rate": [1e-4, 3e-4, 1e-3]}, [0, 10, 20], n_envs=1)
    results = [trial(0, s, v) for s, v in zip((0, 10, 20), (0.8, 0.9, 1.0), strict=True)]
    results += [trial(1, s, 0.92) for s in (0, 10, 20)]
    results += [trial(2, 0, 1.0)]  # best so far, but two seeds are missing
    configs = group(space, results)
    first = configs[0].success  # mean 0.9, sd 0.1, t(2) = 4.303: 0.9 -/+ 0.2484, clipped at 1
    assert first is not None and first.low == pytest.approx(0.6516, abs=1e-4) and first.high == 1.0
    assert not configs[2].complete and configs[2].success is None
    best = best_config(configs)
    assert best is not None and best.index == 1
    tie = [trial(0, 0, 0.9, margin=0.1), trial(1, 0, 0.9, margin=0.3)]
    chosen = best_config(group(make_space({"n_epochs": [5, 10]}, [0], n_envs=1), tie))
    assert chosen is not None and chosen.index == 1  # equal success: the higher margin


def test_report_has_the_table_the_choice_and_the_held_out_evaluation():
    space = make_space({"learning_rate": [1e-4, 3e-4]}, [0, 10, 20], n_envs=1)
    configs = group(space, [trial(c, s, 0.9 + 0.03 * c) for c in (0, 1) for s in (0, 10, 20)])
    best = best_config(configs)
    evaluation = {
        "episodes": 100,
        "policies": {
            name: {"success_rate": rate, "success_ci_low": rate - 0.05, "success_ci_high": rate + 0.03,
                   "mean_joint_margin": 0.15, "violations": 0}
            for name, rate in (("ppo", 0.92), ("baseline", 0.9))
        },
    }  # fmt: skip
    rows = [held_out_row(evaluation, 0, "m0.zip"), held_out_row(evaluation, 10, "m10.zip")]
    text = sweep_markdown(SETTINGS, configs, best, rows)
    assert "| **1** | learning_rate=0.0003 | 3/3 | 0.930 [0.930, 0.930] |" in text
    assert "**Best configuration: 1**" in text
    assert "| 10 | 0.920 [0.870, 0.950] | 0.150 |" in text
    assert "The eq. 13 baseline on the same tasks: 0.900" in text

    over_seeds = held_out_mean(rows)
    assert over_seeds is not None and over_seeds["success_mean"] == pytest.approx(0.92)
    assert over_seeds["success_ci95"] == pytest.approx([0.92, 0.92])
    assert held_out_mean(rows[:1]) == {"success_mean": 0.92, "success_ci95": None} and held_out_mean([]) is None

    partial = sweep_markdown(SETTINGS, group(space, [trial(0, 0, 0.9)]), None, [])
    assert "1 of 6 trials finished" in partial and "Best configuration" not in partial
