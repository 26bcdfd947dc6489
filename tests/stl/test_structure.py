"""The package's own structure: no import cycle, one implementation of each shared idea."""

from __future__ import annotations

import ast
from pathlib import Path

import stl
from stl import syntax as S
from stl.backends import numpy as numpy_backend

ROOT = Path(stl.__file__).resolve().parent


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _import_graph() -> dict[str, set[str]]:
    """Module -> the ``stl`` modules it imports, anywhere in its file.

    Imports inside functions and under ``if TYPE_CHECKING:`` count too: a cycle "broken" by
    deferring one import is still a cycle. ``from pkg import name`` is an edge to ``pkg.name``
    when that is a module, else to ``pkg``.
    """
    files = {_module_name(p): p for p in ROOT.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        edges: set[str] = set()
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*anchor, base] if base else anchor)
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in files else base for a in node.names]
            else:
                continue
            edges |= {t for t in targets if t in files and t != name}
        graph[name] = edges
    return graph


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    for start in sorted(graph):
        if state.get(start):
            continue
        stack = [(start, iter(sorted(graph[start])))]
        path = [start]
        state[start] = 1
        while stack:
            node, children = stack[-1]
            child = next(children, None)
            if child is None:
                state[node] = 2
                stack.pop()
                path.pop()
            elif state.get(child) == 1:
                return [*path[path.index(child):], child]
            elif not state.get(child):
                state[child] = 1
                path.append(child)
                stack.append((child, iter(sorted(graph[child]))))
    return None


def test_no_import_cycle_in_stl():
    graph = _import_graph()
    assert "stl.syntax" in graph and graph["stl.backends.numpy"]  # the walk found the modules
    assert _find_cycle(graph) is None, " -> ".join(_find_cycle(graph) or [])


def test_the_cycle_finder_finds_cycles():
    assert _find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _find_cycle({"a": {"b"}, "b": set()}) is None


def test_language_layer_never_imports_the_backends():
    graph = _import_graph()
    for module in ("stl.errors", "stl._output", "stl._names", "stl.syntax", "stl.parser", "stl.spec"):
        assert not any(m.startswith("stl.backends") for m in graph[module]), module


def test_every_node_class_has_the_shared_equality_and_a_rule_in_every_backend():
    from stl.backends import torch as torch_backend

    classes = [c for c in vars(S).values() if isinstance(c, type) and issubclass(c, S.Node)]
    concrete = [c for c in classes if "__dataclass_fields__" in vars(c)]
    assert len(concrete) >= 19
    for cls in concrete:
        # A dataclass's own __eq__ would be recursive: deep trees need Node's.
        assert cls.__eq__ is S.Node.__eq__ and cls.__hash__ is S.Node.__hash__, cls.__name__
        assert "_pieces" in vars(cls) or any("_pieces" in vars(b) for b in cls.__mro__[1:-2]), cls
        assert numpy_backend.RULES.covers(cls), f"NumPy backend: {cls.__name__}"
        assert torch_backend.RULES.covers(cls), f"torch backend: {cls.__name__}"


def test_one_did_you_mean_and_one_atomic_write():
    """The shared helpers are defined once in stl (every other module imports them)."""
    defined: dict[str, list[str]] = {}
    for path in ROOT.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef):
                defined.setdefault(node.name.lstrip("_"), []).append(_module_name(path))
    assert defined["did_you_mean"] == ["stl._names"]
    assert defined["atomic_write"] == ["stl._output"]
    assert "check_time" in defined and defined["check_time"] == ["stl.backends._inputs"]
