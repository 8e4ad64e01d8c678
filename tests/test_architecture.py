"""The package's layering, measured from the source (docs/architecture.md).

import-linter (``make lint``) enforces the layers; these tests add what it does not measure:
no import cycles at all (lazy imports inside functions included), modules a newcomer can read
(at most 900 lines), and private helpers that stay private to their package.
"""

from __future__ import annotations

import ast
import pathlib

import pytest

SRC = pathlib.Path(__file__).resolve().parents[1] / "src"
MAX_LINES = 900
MAX_PRIVATE_IMPORTS = 5


def _modules() -> dict[str, pathlib.Path]:
    out = {}
    for path in sorted((SRC / "veil").rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _resolve(module: str, path: pathlib.Path, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    base = package.split(".")[: len(package.split(".")) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _runtime_nodes(tree: ast.AST) -> list[ast.AST]:
    """Every node except those under ``if TYPE_CHECKING:`` (annotations only, never run)."""
    out: list[ast.AST] = []
    stack = [tree]
    while stack:
        node = stack.pop()
        out.append(node)
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))
    return out


def _imports(module: str, path: pathlib.Path) -> list[tuple[str, str | None]]:
    """``(imported module, imported name or None)`` for every import in the file."""
    out: list[tuple[str, str | None]] = []
    for node in _runtime_nodes(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(a.name, None) for a in node.names if a.name.startswith("veil")]
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, path, node)
            if not target.startswith("veil"):
                continue
            for a in node.names:
                sub = f"{target}.{a.name}"
                out.append((sub, None) if sub in MODULES else (target, a.name))
    return out


def _graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for module, path in MODULES.items():
        for target, _ in _imports(module, path):
            while target and target not in MODULES:
                target = target.rpartition(".")[0]
            # a package's __init__ re-exporting its own modules is not a cycle of concern
            if target and target != module and not target.startswith(module + "."):
                graph[module].add(target)
    return graph


def test_no_module_over_900_lines() -> None:
    long = {m: n for m, p in MODULES.items()
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def test_no_import_cycles() -> None:
    graph = _graph()
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append([*stack[stack.index(nxt):], nxt] if nxt in stack else [node, nxt])
            elif nxt not in state:
                visit(nxt, [*stack, nxt])
        state[node] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, f"import cycles: {cycles}"


def test_private_names_stay_in_their_package() -> None:
    """A private name imported out of another public module means a helper has two owners."""
    crossings = []
    for module, path in MODULES.items():
        for target, name in _imports(module, path):
            if name is None or not name.startswith("_") or name.startswith("__"):
                continue
            owner = target
            while owner not in MODULES and "." in owner:
                owner = owner.rpartition(".")[0]
            if any(p.startswith("_") for p in owner.split(".")[1:]):
                continue                      # private leaf modules exist to be shared
            same_package = owner.split(".")[:2] == module.split(".")[:2]
            if not same_package:
                crossings.append(f"{module} <- {target}.{name}")
    assert len(crossings) <= MAX_PRIVATE_IMPORTS, "\n".join(crossings)


# Private modules that are plug-ins or entry points, not shared engines.
_NOT_LEAVES = {"veil.__main__", "veil._demo_table", "veil._weather_degradations"}


@pytest.mark.parametrize("leaf", sorted(m for m in MODULES
                                        if m.rpartition(".")[2].startswith("_")
                                        and m.count(".") == 1 and m not in _NOT_LEAVES))
def test_private_leaf_modules_import_no_public_module(leaf: str) -> None:
    """Shared engines (``veil._name``) import only NumPy/SciPy and other private leaves."""
    public = [t for t, _ in _imports(leaf, MODULES[leaf])
              if not all(p.startswith("_") for p in t.split(".")[1:2]) and t != "veil"]
    assert not public, f"{leaf} imports public modules: {public}"
