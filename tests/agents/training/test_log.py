"""The training recording's about page (agents.training.log.about_text)."""

import json

from agents.training.log import about_text
from agents.training.ppo_config import PPOConfig, describe_config


def test_about_page_holds_the_command_settings_and_hyperparameters():
    settings = {"env": "bfr_gym/RandomLine-v3", "seed": 3, "resume": None}
    text = about_text("scripts/train.py --seed 3", settings, describe_config(PPOConfig()))
    assert "`scripts/train.py --seed 3`" in text
    assert json.dumps(settings, indent=2) in text
    assert describe_config(PPOConfig()) in text
    resumed = about_text("scripts/train.py --resume m.zip", settings, None)
    assert "(from the checkpoint)" in resumed and describe_config(PPOConfig()) not in resumed
