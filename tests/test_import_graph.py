"""The import graph, parsed from the sources with ast (late imports in functions too):
layers only import downwards (DESIGN.md) and no module imports itself back."""

from __future__ import annotations

import ast
import itertools
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# top to bottom; a module may import its own package or a package ranked strictly lower
RANK = {
    "airobots_cli": 0,
    "airobots.testing": 0,  # the pytest plugin: a caller of flows, like the CLI
    "airobots.flows": 1,
    "airobots.viewers": 2,
    "airobots.recorder": 2,
    "airobots.sim": 2,
    "airobots.control": 2,
    "airobots.log": 3,
    "airobots.models": 4,
    "airobots.net": 5,  # sockets beside clock and errors; it reads the ports of codecs
    "airobots.outputs": 5,  # the output policy of every command that writes a file
    "airobots.fingerprint": 5,  # the platform a log was made on (numpy, BLAS, PyBullet)
    "airobots.codecs": 6,
    "airobots.clock": 7,
    "airobots.errors": 7,
    "airobots": 7,  # the package's own __init__ (the version)
}


def _module(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _ours(name: str | None) -> bool:
    return name is not None and name.split(".")[0] in ("airobots", "airobots_cli")


def _graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in [*REPO.glob("airobots/**/*.py"), *REPO.glob("airobots_cli/**/*.py")]:
        name = _module(path)
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text("utf-8"))):
            if isinstance(node, ast.Import):
                targets |= {a.name for a in node.names if _ours(a.name)}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and _ours(node.module):
                targets.add(str(node.module))
                # `from airobots.log import layout` imports the module airobots.log.layout
                targets |= {f"{node.module}.{a.name}" for a in node.names}
        graph[name] = targets
    modules = set(graph)
    return {m: {t for t in ts if t in modules and t != m} for m, ts in graph.items()}


def _layer(module: str) -> str:
    parts = module.split(".")
    for n in (2, 1):
        if ".".join(parts[:n]) in RANK:
            return ".".join(parts[:n])
    raise AssertionError(f"{module} belongs to no layer of RANK")


def test_every_module_is_in_a_layer() -> None:
    for module in _graph():
        _layer(module)


def test_layers_import_only_downwards() -> None:
    wrong = []
    for module, targets in _graph().items():
        a = _layer(module)
        for t in targets:
            b = _layer(t)
            if b != a and RANK[b] <= RANK[a]:
                wrong.append(f"{module} -> {t}")
    assert not wrong, "imports against the layer order:\n" + "\n".join(sorted(wrong))


def test_no_import_cycle() -> None:
    graph = _graph()
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    cycles: list[list[str]] = []

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        stack.append(m)
        for t in sorted(graph[m]):
            if state.get(t) == 1:
                cycles.append([*stack[stack.index(t) :], t])
            elif t not in state:
                visit(t, stack)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [])
    # a package's __init__ re-exporting its modules is not a cycle of the design
    real = [c for c in cycles if not any(_is_reexport(a, b) for a, b in itertools.pairwise(c))]
    assert not real, "import cycles:\n" + "\n".join(" -> ".join(c) for c in real)


def _is_reexport(a: str, b: str) -> bool:
    """a is a package whose __init__ imports its own submodule b."""
    return b.startswith(a + ".")


@pytest.mark.parametrize("pair", [("airobots.models.delta", "airobots.models.vehicle")])
def test_the_old_circle_is_gone(pair: tuple[str, str]) -> None:
    graph = _graph()
    a, b = pair
    assert not (b in graph[a] and a in graph[b])
