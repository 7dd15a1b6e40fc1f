"""The documentation site builds with --strict, and every env id has a page with its observation table.

`mkdocs build --strict` fails on a broken link, a missing page, an unresolved reference, a docstring mkdocstrings
cannot render or an id of `bfr_gym.ENV_IDS` without a page (docs/hooks/env_pages.py); building it here makes such
a change fail the suite, not only the README's test command.
"""

import os
import re
import subprocess
import sys
from html import unescape
from pathlib import Path

import pytest

import bfr_gym
from bfr_gym.envs.observation import FIELDS

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("site")
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"), "-d", str(out)],
        cwd=ROOT,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, f"mkdocs build --strict failed:\n{result.stdout}\n{result.stderr}"
    return out


def _text(page: Path) -> str:
    """A built page's article, tags stripped."""
    html = page.read_text(encoding="utf-8")
    article = html[html.index("<article") : html.index("</article>")]
    return unescape(re.sub(r"<[^>]+>", " ", article))


def _env_pages(site: Path) -> dict[str, str]:
    """Each env id's page text, found by the id's summary table (whatever the page's file is called)."""
    pages: dict[str, str] = {}
    for page in (site / "environments").glob("*/index.html"):
        text = _text(page)
        for env_id in bfr_gym.ENV_IDS:
            if f'gymnasium.make("{env_id}")' in text:
                assert env_id not in pages, f"{env_id} has two pages"
                pages[env_id] = text
    return pages


def test_every_env_id_has_a_page_with_the_observation_table_and_the_arguments(site):
    pages = _env_pages(site)
    assert set(pages) == set(bfr_gym.ENV_IDS)
    for env_id, text in pages.items():
        for name, size in FIELDS:
            assert re.search(rf"\b{name}\s+{size}\b", text), f"{env_id}: no observation row {name} ({size})"
        for section in ("Description", "Observation Space", "Episode End", "Version History"):
            assert section in text, f"{env_id}: no {section} section"
        # The arguments table is generated from the env's own checks: every common kwarg with a refusal.
        for kwarg in ("robot", "control_rate", "tracking_tolerance"):
            assert f"{kwarg} " in text, f"{env_id}: argument {kwarg} missing"
        assert "control_rate must be a finite number in [500, 100000] Hz" in text


def test_the_obstacle_page_lists_the_obstacle_entries(site):
    text = _env_pages(site)["bfr_gym/ObstacleLine-v3"]
    assert "obstacle_distance" in text and "obstacle_direction" in text
    assert "Box(-1.0, 1.0, (94,), float32)" in text


def test_the_api_reference_and_the_results_pages_are_built(site):
    assert "joint_limit_avoidance" in _text(site / "api" / "control" / "index.html")
    assert "LookaheadPolicy" in _text(site / "api" / "agents" / "index.html")
    assert "0.972 [0.954, 0.983]" in _text(site / "results" / "index.html")
    # agents/policies/README.md, shown by the results section.
    assert "la4" in _text(site / "results" / "policies" / "index.html")
