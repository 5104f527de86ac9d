"""The layout's rules, read from the sources: no import cycle among graspexp's modules, and
graspexp imports at the top of a module (inside a function only in the CLI, whose commands
import what they run after `main` chose the GL backend)."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "graspexp"
#: Modules whose functions may import graspexp modules, and why.
LAZY_OK = {"graspexp.cli": "each command imports what it runs, after main() set MUJOCO_GL"}


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


MODULES = _modules()


def _imported(node: ast.AST, here: str) -> list[str]:
    """The graspexp modules an import statement imports (a `from pkg import name` of a
    submodule counts as that submodule)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name.split(".")[0] == "graspexp"]
    if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
        if node.module.split(".")[0] != "graspexp":
            return []
        subs = [f"{node.module}.{a.name}" for a in node.names]
        return [s for s in subs if s in MODULES] or [node.module]
    return []


def _edges(lazy: bool) -> dict[str, set[str]]:
    """module -> the graspexp modules it imports at its top level (lazy=False) or inside its
    functions (lazy=True)."""
    graph = {}
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text(), str(path))
        found: set[str] = set()
        top = {id(n) for n in tree.body}
        for node in tree.body:  # `if TYPE_CHECKING:` imports count as the module's own
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                top |= {id(n) for n in node.body}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom) and (id(node) in top) != lazy:
                found |= {m for m in _imported(node, name) if m != name}
        graph[name] = found
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return [*stack[stack.index(m) :], m]
            if m not in state and (found := visit(m)):
                return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


def test_the_modules_import_each_other_without_a_cycle():
    graph = _edges(lazy=False)
    assert len(graph) > 30
    # A package's __init__ re-exporting its submodules is not a cycle of theirs.
    acyclic = {n: {m for m in ms if not (m == n.rsplit(".", 1)[0] and n.count("."))}
               for n, ms in graph.items()}  # fmt: skip
    assert _cycle(acyclic) is None, " -> ".join(_cycle(acyclic))


def test_the_cycle_check_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_graspexp_imports_sit_at_the_top_of_their_modules():
    lazy = {n: ms for n, ms in _edges(lazy=True).items() if ms and n not in LAZY_OK}
    assert lazy == {}
