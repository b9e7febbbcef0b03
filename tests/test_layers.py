"""The architecture as a test: sdql's import graph has no cycle, no module imports from a
layer above its own, and no function is longer than a screenful or two.

Every import is read from the source with ``ast``, those inside functions included (a
lazy import is still a dependency). Run ``python -m pytest tests/test_layers.py`` to see
the graph checked; the layers are listed below, lowest first.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SDQL = Path(__file__).resolve().parents[1] / "sdql"

#: Each layer may import from its own and the ones before it, never from a later one.
LAYERS = [
    # Infrastructure: errors, checks, files, signals, progress, compilation, fan-out.
    {
        "sdql._version",
        "sdql.errors",
        "sdql._validate",
        "sdql._io",
        "sdql.interrupts",
        "sdql.progress",
        "sdql.compiled",
        "sdql.distribute",
        "sdql._figure",
    },
    {"sdql.systems"},  # plants
    {"sdql.integrate"},  # RK4 and the hold of T
    {"sdql.response"},  # closed-form step responses
    {"sdql.tasks"},  # rewards, termination, shaping, the system kinds
    {"sdql.envs"},  # Gymnasium environments
    # The settings schema and the learners: one layer, as the schema's checks use the
    # learners' own value types (an ε schedule) and the learners take their defaults,
    # checks and names from the schema.
    # sdql.logs (CSV, TensorBoard, the CLI's log echo) reads a learner's status;
    # sdql._signatures writes the learners' typed signatures from the schema.
    {"sdql.settings", "sdql.learn", "sdql.logs", "sdql._signatures"},
    {"sdql.plots"},  # figures
    {"sdql.experiments"},  # configs, run folders, sweeps, studies
    {"sdql.multiagent"},  # the supervisor and its missions
    {"sdql.bench"},  # sdql bench
    {"sdql.reproduction"},  # sdql reproduce and its report
    {"sdql.cli", "sdql.__main__"},  # the command line
]
MAX_FUNCTION_LINES = 100


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SDQL.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def is_module(name: str) -> bool:
    base = SDQL.parent / name.replace(".", "/")
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def imports(path: Path) -> set[str]:
    """The sdql modules that ``path`` imports, anywhere in it."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text("utf-8"))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("sdql")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("sdql"):
                continue
            # ``from package import submodule`` depends on the submodule, not on what
            # the package's __init__ gathers; any other name comes from the module.
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.add(sub if is_module(sub) else target)
    found.discard("sdql")  # the root only registers the environments
    found.discard(name)
    return found


GRAPH = {module_name(p): imports(p) for p in sorted(SDQL.rglob("*.py"))}


def layer(name: str) -> int:
    for i, members in enumerate(LAYERS):
        if any(name == m or name.startswith(m + ".") for m in members):
            return i
    raise AssertionError(f"{name} is in no layer; add it to LAYERS")


def test_every_module_is_in_a_layer():
    for name in GRAPH:
        if name != "sdql":
            layer(name)


@pytest.mark.parametrize("name", sorted(n for n in GRAPH if n != "sdql"))
def test_no_module_imports_from_a_higher_layer(name):
    upward = sorted(t for t in GRAPH[name] if t != "sdql" and layer(t) > layer(name))
    assert upward == [], f"{name} (layer {layer(name)}) imports {upward}"


def test_the_import_graph_has_no_cycle():
    # Depth-first search; a back edge closes a cycle, reported with its path.
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for target in sorted(GRAPH.get(node, ())):
            if target not in GRAPH:
                continue
            if state.get(target) == 1:
                cycles.append([*stack[stack.index(target) :], target])
            elif target not in state:
                visit(target)
        stack.pop()
        state[node] = 2

    for node in sorted(GRAPH):
        if node not in state:
            visit(node)
    assert cycles == []


def test_no_function_is_longer_than_a_screenful_or_two():
    long = []
    for path in sorted(SDQL.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text("utf-8"))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = node.end_lineno - node.lineno + 1  # type: ignore[operator]
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{module_name(path)}.{node.name}: {lines} lines")
    assert long == []


def test_the_graph_was_read():
    assert len(GRAPH) > 60
    assert "sdql.experiments.config" in GRAPH["sdql.experiments.runner"]
    assert "sdql.learn.kernels" in GRAPH["sdql.learn.sdql"]
