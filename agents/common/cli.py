"""Command-line plumbing the scripts share, written once: the environment options and the rerun sinks.

Every script that makes an env takes ``--env``, ``--env-kwargs`` (a JSON object of ``gymnasium.make`` keyword
arguments) and ``--robot`` (a shortcut for the ``robot`` kwarg), checks them before any long work starts,
and exits with status 2 and the env's own message when they are wrong. Scripts that record write an ``.rrd``
file and, with ``--spawn``, stream to a viewer as well (:func:`rerun_sinks`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import gymnasium as gym

import bfr_gym
from agents.common.seeds import DEFAULT_ENV_ID
from bfr_gym.errors import BfrGymError
from bfr_gym.robot import ROBOT_NAMES


def json_object(text: str) -> dict[str, Any]:
    """``argparse`` type of ``--env-kwargs``: a JSON object, or a message saying what was wrong."""
    example = """e.g. '{"free_axes": "ry"}'"""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not JSON ({exc}); give an object, {example}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"a JSON object is needed, {example}, got {text!r}")
    return value


def add_env_arguments(parser: argparse.ArgumentParser, default: str = DEFAULT_ENV_ID) -> None:
    """Add ``--env``, ``--env-kwargs`` and ``--robot`` to ``parser``; read them back with :func:`env_kwargs`."""
    parser.add_argument("--env", default=default, choices=bfr_gym.ENV_IDS, help="environment id (default: %(default)s)")
    parser.add_argument(
        "--env-kwargs",
        type=json_object,
        default={},
        metavar="JSON",
        help='keyword arguments of gymnasium.make as a JSON object, e.g. \'{"free_axes": "ry"}\' for '
        "LineTracking-v2 (default: none)",
    )
    parser.add_argument(
        "--robot",
        default=None,
        metavar="NAME|FILE",
        help=f"the env's robot: one of {', '.join(ROBOT_NAMES)} or the path of an MJCF file (docs/robots.md); "
        "the same as --env-kwargs '{\"robot\": ...}' (default: lwr4plus)",
    )


def env_kwargs(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, Any]:
    """The ``gymnasium.make`` kwargs of ``args`` (``--robot`` merged in), after making one env with them:
    a bad id, kwarg or robot file ends the script here (status 2) with the env's message."""
    kwargs = dict(args.env_kwargs)
    if args.robot is not None:
        if kwargs.get("robot", args.robot) != args.robot:
            parser.error(f"--robot {args.robot} and --env-kwargs robot {kwargs['robot']!r} disagree: give one")
        kwargs["robot"] = args.robot
    try:
        gym.make(args.env, **kwargs).close()
    except (BfrGymError, TypeError) as exc:  # TypeError: a kwarg the env does not take
        parser.error(f"{args.env} with {json.dumps(kwargs)}: {exc}")
    return kwargs


def rerun_sinks(path: Path, spawn: bool) -> list[Any]:
    """Where a script's recording goes: the file ``path`` and, with ``spawn``, a rerun viewer started here.
    (rerun is imported here, not with this module, which scripts without recordings use too.)"""
    import rerun as rr

    sinks: list[Any] = [rr.FileSink(str(path))]
    if spawn:
        rr.spawn(connect=False)
        sinks.append(rr.GrpcSink())
    return sinks
