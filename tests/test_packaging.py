"""Packaging promises: pyproject.toml declares compatible ranges, requirements.lock pins one tested set inside them.

A library that pins its dependencies exactly cannot be installed beside anything else (`pip install . torch==2.15.0`
was refused), so the metadata says what the code works with and the lock says what the README and CI install.
These checks read the two files only; nothing is downloaded.
"""

import importlib.metadata
import tomllib
from pathlib import Path
from typing import Any

import pytest
from packaging.requirements import Requirement
from packaging.utils import NormalizedName, canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
PROJECT: dict[str, Any] = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
SELF = canonicalize_name(PROJECT["name"])


def _lock() -> dict[NormalizedName, Version]:
    """requirements.lock as {name: version}; every line must be one exact `name==version` pin."""
    pins: dict[NormalizedName, Version] = {}
    for line in (ROOT / "requirements.lock").read_text(encoding="utf-8").splitlines():
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        requirement = Requirement(text)
        (spec,) = requirement.specifier
        assert spec.operator == "==" and not requirement.extras and requirement.marker is None, line
        name = canonicalize_name(requirement.name)
        assert name not in pins, f"{name} is locked twice"
        pins[name] = Version(spec.version)
    return pins


LOCK = _lock()


def _requirements(group: str | None) -> list[Requirement]:
    """[project].dependencies (group None) or one optional extra, without the extras' references to this project."""
    texts = PROJECT["dependencies"] if group is None else PROJECT["optional-dependencies"][group]
    return [r for r in map(Requirement, texts) if canonicalize_name(r.name) != SELF]


GROUPS: list[str | None] = [None, *PROJECT["optional-dependencies"]]
DECLARED = [requirement for group in GROUPS for requirement in _requirements(group)]


def _declared(name: str) -> list[Requirement]:
    found = [r for r in DECLARED if canonicalize_name(r.name) == canonicalize_name(name)]
    assert found, f"{name} is not declared"
    return found


def test_the_project_declares_dependencies_and_the_lock_is_read():
    assert len(_requirements(None)) >= 10
    assert {"sweep", "rllib", "dev"} <= set(PROJECT["optional-dependencies"])
    assert len(LOCK) > len(DECLARED)


@pytest.mark.parametrize("requirement", DECLARED, ids=str)
def test_no_dependency_is_pinned_and_each_has_a_lower_bound(requirement):
    operators = {spec.operator for spec in requirement.specifier}
    assert not operators & {"==", "==="}, f"{requirement}: declare a range; exact pins go in requirements.lock"
    assert ">=" in operators, f"{requirement}: give the lowest version the code is tested with"


@pytest.mark.parametrize("requirement", DECLARED, ids=str)
def test_the_lock_pins_every_dependency_inside_its_declared_range(requirement):
    name = canonicalize_name(requirement.name)
    assert name in LOCK, f"{requirement} is not in requirements.lock"
    assert requirement.specifier.contains(LOCK[name], prereleases=True), f"locked {LOCK[name]} is outside {requirement}"


@pytest.mark.parametrize(
    ("name", "version"),
    [
        # The releases that the exact pins refused beside them (pip's ResolutionImpossible).
        ("torch", "2.15.0"),
        ("torch", "2.14.1"),
        ("numpy", "2.4.4"),
    ],
)
def test_newer_and_slightly_older_releases_are_accepted(name, version):
    for requirement in _declared(name):
        assert requirement.specifier.contains(version), f"{requirement} refuses {name} {version}"


def test_the_rllib_extra_lists_what_rays_rllib_extra_adds_apart_from_its_gymnasium_pin():
    """ray's rllib extra pins gymnasium below ours, so the rllib extra lists that extra's other packages instead."""
    try:
        ray_requires = importlib.metadata.requires("ray") or []
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("ray is not installed (the sweep and rllib extras are)")

    def ray_extra(extra: str) -> dict[NormalizedName, Requirement]:
        environment = {"extra": extra}
        return {
            canonicalize_name(r.name): r
            for r in map(Requirement, ray_requires)
            if r.marker is None or r.marker.evaluate(environment)
        }

    rllib = ray_extra("rllib")
    gymnasium = rllib.pop(canonicalize_name("gymnasium"))
    assert not gymnasium.specifier.contains(LOCK[canonicalize_name("gymnasium")]), (
        f"ray's rllib extra now allows the locked gymnasium ({gymnasium}): depend on ray[rllib] and drop the list"
    )
    covered = set(ray_extra("tune")) | {canonicalize_name(r.name) for r in _requirements(None) + _requirements("rllib")}
    assert set(rllib) <= covered, f"ray's rllib extra also needs {sorted(set(rllib) - covered)}"
