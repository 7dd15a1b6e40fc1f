"""MkDocs hook: the generated parts of the environment pages, read from the registered envs themselves.

An env page (``docs/environments/*.md``) holds its prose as the env class's docstring, rendered by mkdocstrings,
and these markers, which this hook replaces with tables built from the code:

* ``<!-- env-glance: ID -->``: Gymnasium's summary box (spaces, episode length, render modes, vector env, import);
* ``<!-- env-obstacle-entries: ID -->``: the observation entries after the common 62, index by index, with the
  arm geom each one belongs to (ObstacleLine-v3);
* ``<!-- env-arguments: ID -->``: every keyword argument with its default (from the signatures) and what
  ``gymnasium.make`` answers to a wrong value (the env's own check, so the accepted range is the code's).

On every page, an id written as code (``RandomLine-v3`` or ``bfr_gym/RandomLine-v3``, as the docstrings say
"As ``RandomLine-v3``") becomes a link to its page.

The build fails when an id of :data:`bfr_gym.ENV_IDS` has no page, when a wrong value is accepted, or when an
argument has no wrong value listed here.
"""

from __future__ import annotations

import html
import inspect
import re
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
from mkdocs.exceptions import PluginError
from mkdocs.utils import get_relative_url

import bfr_gym
from bfr_gym.envs.base import BoundedRedundancyEnv
from bfr_gym.envs.observation import SIZE

MARKER = re.compile(r"<!-- env-(?P<kind>glance|obstacle-entries|arguments): (?P<id>\S+) -->")
CONSTANTS = re.compile(r"<!-- constants: (?P<module>[\w.]+) (?P<names>[\w ]+?) -->")

#: A wrong value for every keyword argument of the envs: the table shows what ``gymnasium.make`` says to it.
WRONG_VALUES: dict[str, Any] = {
    "free_axes": "xy",
    "bounds": -1.0,
    "shrink_to_goal": "no",
    "start": "origin",
    "end": (0.0, 0.0, 9.0),
    "orientation": (1.0, 0.0),
    "speed": 2.0,
    "q0": (3.0,) * 7,
    "robot": "ur5",
    "tool_length": 0.6,
    "kp": 0.0,
    "self_motion_limit": -1.0,
    "tracking_tolerance": 0.0,
    "null_space_speed": 0.0,
    "plant": "soft",
    "feedback": "encoder",
    "mass_scale": (0.5, 20.0),
    "servo_gain_scale": (1.2, 0.8),
    "control_rate": 100.0,
    "action_rate": 30.0,
    "reward_weights": {"bonus": 1.0},
    "render_mode": "rgb",
    "render_size": (2000, 2000),
    "controller_implementation": "numpy",
}

_rendered: set[str] = set()
#: Each id's page (site-relative URL), from the page that holds its glance marker.
_pages: dict[str, str] = {}


def _entry_point(env_id: str) -> type[BoundedRedundancyEnv]:
    spec = gym.spec(env_id)
    module, _, name = str(spec.entry_point).partition(":")
    cls = getattr(__import__(module, fromlist=[name]), name)
    assert issubclass(cls, BoundedRedundancyEnv), env_id
    return cls  # type: ignore[no-any-return]


def _parameters(cls: type) -> list[inspect.Parameter]:
    """The keyword arguments an env class takes: its own, then (through ``**kwargs``) its bases' in order."""
    found: dict[str, inspect.Parameter] = {}
    for klass in cls.__mro__:
        if "__init__" not in vars(klass) or klass is object or not issubclass(klass, BoundedRedundancyEnv):
            continue
        parameters = list(inspect.signature(klass.__init__).parameters.values())[1:]
        for parameter in parameters:
            if parameter.kind not in (parameter.VAR_KEYWORD, parameter.VAR_POSITIONAL):
                found.setdefault(parameter.name, parameter)
        if not any(p.kind is p.VAR_KEYWORD for p in parameters):
            break
    return list(found.values())


def _code(value: Any) -> str:
    if isinstance(value, np.ndarray):
        value = value.round(6).tolist()
    text = repr(value).replace("|", "\\|")
    return f"`{text}`"


def _text(message: str) -> str:
    """A message as table-cell Markdown: no column breaks, no attribute lists (``{...}``), no raw HTML."""
    return html.escape(message, quote=False).replace("|", "\\|").replace("{", "&#123;").replace("}", "&#125;")


def _glance(env_id: str) -> str:
    cls = _entry_point(env_id)
    spec = gym.spec(env_id)
    env = gym.make(env_id)
    try:
        steps = spec.max_episode_steps
        fps = env.metadata["render_fps"]
        vector = (
            f'native: `gymnasium.make_vec("{env_id}", num_envs=N, vectorization_mode="vector_entry_point")`'
            if env_id in bfr_gym.NATIVE_VECTOR_IDS
            else "none native: `gymnasium.make_vec` steps single envs"
        )
        rows = [
            ("Action Space", f"`{env.action_space}`"),
            ("Observation Space", f"`{env.observation_space}`"),
            ("Episode length", f"at most {steps} steps at {fps} Hz ({steps / fps:g} s)"),
            ("Render modes", ", ".join(f'`"{mode}"`' for mode in cls.metadata["render_modes"])),
            ("Vector env", vector),
            ("Import", f'`import bfr_gym; gymnasium.make("{env_id}")`'),
            ("Entry point", f"`{spec.entry_point}`"),
        ]
    finally:
        env.close()
    header = [f"| id | `{env_id}` |", "|---|---|"]
    return "\n".join([*header, *(f"| {name} | {value} |" for name, value in rows)]) + "\n"


def _obstacle_entries(env_id: str) -> str:
    env = gym.make(env_id)
    try:
        world = env.unwrapped.world
        model = env.unwrapped.model
        names = [model.geom(int(g)).name or f"geom {int(g)}" for g in world.arm_geoms]
    finally:
        env.close()
    n = len(names)
    rows = ["| index | entry | arm geom |", "|---:|---|---|"]
    rows += [f"| {SIZE + i} | `obstacle_distance` | `{name}` |" for i, name in enumerate(names)]
    rows += [
        f"| {SIZE + n + 3 * i}–{SIZE + n + 3 * i + 2} | `obstacle_direction` (x, y, z) | `{name}` |"
        for i, name in enumerate(names)
    ]
    return (
        f"Indices {SIZE}–{SIZE + 4 * n - 1} of the `{env_id}` observation on the default robot "
        f"({n} arm geoms; another robot has its own count):\n\n" + "\n".join(rows) + "\n"
    )


def _answer(env_id: str, name: str, value: Any) -> str:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium warns about an unknown render_mode before the env refuses it
        try:
            env = gym.make(env_id, **{name: value})
        except bfr_gym.BfrGymError as error:
            return str(error)
    env.close()
    raise PluginError(f"{env_id}: {name}={value!r} was accepted; give docs/hooks/env_pages.py a wrong value")


def _arguments(env_id: str) -> str:
    rows = [
        '<div class="env-arguments" markdown>',
        "",
        "| argument | default | a wrong value | what `gymnasium.make` says to it |",
        "|---|---|---|---|",
    ]
    for parameter in _parameters(_entry_point(env_id)):
        if parameter.name not in WRONG_VALUES:
            raise PluginError(f"{env_id} takes {parameter.name!r}: add a wrong value for it to docs/hooks/env_pages.py")
        value = WRONG_VALUES[parameter.name]
        answer = _text(_answer(env_id, parameter.name, value))
        default = "(required)" if parameter.default is parameter.empty else _code(parameter.default)
        rows.append(f"| `{parameter.name}` | {default} | {_code(value)} | {answer} |")
    return "\n".join([*rows, "", "</div>"]) + "\n"


def _constants(module_name: str, names: list[str]) -> str:
    """``NAME = value``: the ``#:`` comment above it, for module constants that a table refers to by name."""
    module = __import__(module_name, fromlist=["_"])
    lines = inspect.getsource(module).splitlines()
    items = []
    for name in names:
        where = next((i for i, line in enumerate(lines) if re.match(rf"{name}\b.*=", line)), None)
        if where is None or not hasattr(module, name):
            raise PluginError(f"{module_name} has no constant {name}")
        comment = lines[where - 1].strip() if where else ""
        about = comment.removeprefix("#:").strip() if comment.startswith("#:") else ""
        items.append(f"* `{name} = {getattr(module, name)!r}`{': ' + _text(about) if about else ''}")
    return "\n".join(items) + "\n"


BUILDERS = {"glance": _glance, "obstacle-entries": _obstacle_entries, "arguments": _arguments}


def on_page_markdown(markdown: str, page: Any, **kwargs: Any) -> str:
    def replace(match: re.Match[str]) -> str:
        env_id = match["id"]
        if env_id not in bfr_gym.ENV_IDS:
            raise PluginError(f"{page.file.src_path}: {env_id!r} is not a registered id ({bfr_gym.ENV_IDS})")
        _rendered.add(env_id)
        return BUILDERS[match["kind"]](env_id)

    markdown = CONSTANTS.sub(lambda m: _constants(m["module"], m["names"].split()), markdown)
    return MARKER.sub(replace, markdown)


def on_files(files: Any, **kwargs: Any) -> Any:
    _rendered.clear()
    _pages.clear()
    for file in files.documentation_pages():
        with open(file.abs_src_path, encoding="utf-8") as text:
            for match in MARKER.finditer(text.read()):
                if match["kind"] == "glance":
                    _pages[match["id"]] = file.url
    return files


def on_page_content(html: str, page: Any, **kwargs: Any) -> str:
    def link(match: re.Match[str]) -> str:
        env_id = match["id"] if match["id"].startswith("bfr_gym/") else f"bfr_gym/{match['id']}"
        if env_id not in _pages or _pages[env_id] == page.file.url:
            return match[0]
        return f'<a href="{get_relative_url(_pages[env_id], page.file.url)}">{match[0]}</a>'

    names = "|".join(re.escape(env_id.removeprefix("bfr_gym/")) for env_id in bfr_gym.ENV_IDS)
    # Not inside a link already: the code must not be followed by a closing </a>.
    pattern = re.compile(rf"<code>(?P<id>(?:bfr_gym/)?(?:{names}))</code>(?!</a>)")
    return pattern.sub(link, html)


def on_post_build(**kwargs: Any) -> None:
    missing = sorted(set(bfr_gym.ENV_IDS) - _rendered)
    if missing:
        raise PluginError(f"no page in docs/environments/ describes {missing}")
