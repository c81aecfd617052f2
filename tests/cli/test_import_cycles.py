"""No module of the package imports itself back through others (lazy imports inside functions included)."""

from __future__ import annotations

import ast
from pathlib import Path

import carefulness_ros

PACKAGE = Path(carefulness_ros.__file__).parent


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _type_checking(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
        or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


def _runtime_nodes(node: ast.AST) -> list[ast.AST]:
    """Every node below `node` except those under `if TYPE_CHECKING:` (type-only imports run never)."""
    out = []
    for child in ast.iter_child_nodes(node):
        if _type_checking(child):
            out += [n for c in getattr(child, "orelse", []) for n in (c, *_runtime_nodes(c))]
            continue
        out += [child, *_runtime_nodes(child)]
    return out


def _imports(path: Path, known: dict[str, Path]) -> set[str]:
    found = set()
    for node in _runtime_nodes(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:  # `from pkg import module` names the module, `from module import x` the module
                name = f"{node.module}.{alias.name}"
                found.add(name if name in known else node.module)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {m for m in found if m in known}


def _cycle(graph: dict[str, set[str]]) -> list[str]:
    """One import cycle as a path a -> ... -> a, or [] when there is none (depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: finished
    path: list[str] = []

    def visit(module: str) -> list[str]:
        state[module] = 1
        path.append(module)
        for dep in sorted(graph[module]):
            if state.get(dep) == 1:
                return [*path[path.index(dep):], dep]
            if dep not in state and (found := visit(dep)):
                return found
        path.pop()
        state[module] = 2
        return []

    for module in sorted(graph):
        if module not in state and (found := visit(module)):
            return found
    return []


def test_the_cycle_finder_finds_a_planted_cycle() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) == []


def test_type_only_imports_do_not_count_and_lazy_ones_do(tmp_path: Path) -> None:
    known = {"carefulness_ros.x": tmp_path, "carefulness_ros.y": tmp_path, "carefulness_ros.z": tmp_path}
    source = tmp_path / "m.py"
    source.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from carefulness_ros.x import A\n"
                      "def f():\n    from carefulness_ros.y import B\n    import carefulness_ros.z\n")
    assert _imports(source, known) == {"carefulness_ros.y", "carefulness_ros.z"}


def test_the_package_has_no_import_cycles() -> None:
    modules = _modules()
    assert "carefulness_ros.cli.main" in modules and "carefulness_ros.ros.spin" in modules
    graph = {name: _imports(path, modules) - {name} for name, path in modules.items()}
    assert graph["carefulness_ros.cli.main"], "the import scan found nothing: it is broken"
    assert _cycle(graph) == [], " -> ".join(_cycle(graph))
