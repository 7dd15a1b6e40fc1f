"""Griffe extension for the API pages: Sphinx cross-reference roles in docstrings become links.

The docstrings are Google style ("Args:", "Returns:", "Raises:") but refer to other objects the Sphinx way,
``:class:`bfr_gym.envs.reward.RewardWeights```, ``:func:`~bfr_gym.robot.dh.arm_mjcf```, ``:meth:`snapshot```.
Markdown would print the role and the backticks as they are. This extension rewrites each role into an
*optional* autorefs reference: a link where the target is rendered somewhere on the site, plain code where it
is not (an unresolved optional reference is no error, so ``mkdocs build --strict`` fails only on real broken
links). Relative names are looked up from the object outwards (its class, its module), as Sphinx does.
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|obj|exc|const|type):`(?P<target>[^`]+)`")


def _path_of(obj: griffe.Object | griffe.Alias) -> str:
    if isinstance(obj, griffe.Alias):
        try:
            return obj.target_path
        except Exception:  # an alias whose target is outside the loaded packages
            return obj.path
    return obj.path


def _resolve(scope: griffe.Object, name: str) -> str:
    """The full dotted path ``name`` means inside ``scope``, or ``name`` itself when nothing defines it."""
    if name.split(".", 1)[0] in ("bfr_gym", "agents", "scripts"):
        return name
    head, _, rest = name.partition(".")
    current: griffe.Object | None = scope
    while current is not None:
        member = current.members.get(head)
        if member is not None:
            path = _path_of(member)
            return f"{path}.{rest}" if rest else path
        current = current.parent
    return name


def _rewrite(scope: griffe.Object, text: str) -> str:
    def replace(match: re.Match[str]) -> str:
        written = match["target"].strip()
        shorten = written.startswith("~")
        name = written.lstrip("~.").removesuffix("()")
        shown = name.rsplit(".", 1)[-1] if shorten else name
        identifier = _resolve(scope, name)
        return f'<autoref identifier="{html.escape(identifier)}" optional><code>{html.escape(shown)}</code></autoref>'

    return ROLE.sub(replace, text)


class SphinxRoles(griffe.Extension):
    """Rewrite the Sphinx roles of every docstring of a loaded package (see the module docstring)."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        self._walk(pkg)

    def _walk(self, obj: griffe.Object) -> None:
        if obj.docstring is not None:
            scope = obj if isinstance(obj, (griffe.Class, griffe.Module)) else (obj.parent or obj)
            obj.docstring.value = _rewrite(scope, obj.docstring.value)
        for member in obj.members.values():
            if not isinstance(member, griffe.Alias):
                self._walk(member)
