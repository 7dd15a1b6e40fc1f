"""agents/ by concern: each subpackage says its concern in one line, no module is long, and imports flow one way
(common <- policies <- evaluation <- training <- bench, sweep) with no circle, function-level imports included."""

import ast
from pathlib import Path

import pytest

AGENTS = Path(__file__).resolve().parents[2] / "agents"
#: Each subpackage and the subpackages it may import from.
LAYERS = {
    "common": set(),
    "policies": {"common"},
    "evaluation": {"common", "policies"},
    "training": {"common", "policies", "evaluation"},
    "bench": {"common", "policies", "evaluation", "training"},
    "sweep": {"common", "policies", "evaluation", "training"},
}
MAX_LINES = 310


def _modules() -> dict[str, Path]:
    found = {}
    for path in sorted(AGENTS.rglob("*.py")):
        parts = path.relative_to(AGENTS.parent).with_suffix("").parts
        found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """The agents modules ``path`` imports, at any depth of its code."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "agents":
            for alias in node.names:
                full = f"{node.module}.{alias.name}"
                names.add(full if full in modules else node.module)
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names if alias.name.split(".")[0] == "agents")
    return {name for name in names if name in modules}


def test_every_subpackage_states_its_concern_in_one_line():
    packages = sorted(p.parent.name for p in AGENTS.glob("*/__init__.py"))
    assert packages == sorted(LAYERS)
    for name in packages:
        doc = ast.get_docstring(ast.parse((AGENTS / name / "__init__.py").read_text()))
        assert doc and "\n" not in doc, name


@pytest.mark.parametrize("name", sorted(_modules()))
def test_every_module_has_a_docstring_and_stays_short(name):
    path = _modules()[name]
    assert ast.get_docstring(ast.parse(path.read_text())), name
    assert len(path.read_text().splitlines()) <= MAX_LINES, name


def test_imports_flow_one_way_without_a_circle():
    modules = _modules()
    graph = {name: _imports(path, modules) - {name} for name, path in modules.items()}
    for name, targets in graph.items():
        if name.count(".") < 2 or name.split(".")[1] not in LAYERS:
            continue  # agents/__init__.py and the former-path module agents/ppo.py
        layer = name.split(".")[1]
        for target in targets:
            if target.count(".") >= 1 and target.split(".")[1] in LAYERS:
                assert target.split(".")[1] in LAYERS[layer] | {layer}, f"{name} imports {target}"
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(name: str, path: list[str]) -> None:
        state[name] = 1
        for target in sorted(graph[name]):
            assert state.get(target) != 1, " -> ".join([*path, name, target])
            if target not in state:
                visit(target, [*path, name])
        state[name] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [])
