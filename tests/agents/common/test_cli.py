"""agents.common.cli: the env options every script shares."""

import argparse

import pytest

from agents.common.cli import add_env_arguments, env_kwargs, rerun_sinks


def parse(*argv):
    parser = argparse.ArgumentParser(prog="script")
    add_env_arguments(parser)
    args = parser.parse_args(argv)
    return env_kwargs(parser, args)


def test_robot_is_merged_into_the_env_kwargs():
    assert parse("--robot", "panda", "--env-kwargs", '{"kp": 50}') == {"kp": 50, "robot": "panda"}
    assert parse() == {}


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--env-kwargs", "[1]"], "a JSON object is needed"),
        (["--env-kwargs", "{x"], "not JSON"),
        (["--robot", "ur5"], "unknown robot 'ur5'"),
        (["--env-kwargs", '{"kp": -1}'], "kp"),
        (["--env-kwargs", '{"colour": 1}'], "colour"),
        (["--robot", "panda", "--env-kwargs", '{"robot": "iiwa14"}'], "disagree"),
    ],
)
def test_bad_env_options_exit_with_status_2_and_say_why(capsys, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        parse(*argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_a_recording_goes_to_its_file_without_a_viewer(tmp_path):
    import rerun as rr

    sinks = rerun_sinks(tmp_path / "run.rrd", spawn=False)
    assert len(sinks) == 1 and isinstance(sinks[0], rr.FileSink)
