"""The project's import structure: no import cycle in any package, and layers that import one way.

Imports inside functions and under ``if TYPE_CHECKING:`` count too: a cycle "broken" by deferring
one import is still a cycle (docs/stl-architecture.md, style guide).
"""

from __future__ import annotations

import ast
from pathlib import Path

import adversarial
import stl

REPO = Path(stl.__file__).resolve().parents[1]
#: import package -> its folder (``plugins/`` installs as ``stl_adversarial_plugins``).
PACKAGES = {
    "stl": Path(stl.__file__).resolve().parent,
    "adversarial": Path(adversarial.__file__).resolve().parent,
    "stl_adversarial_plugins": REPO / "plugins",
}


def module_files(packages: dict[str, Path] = PACKAGES) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` file of ``packages``."""
    files: dict[str, Path] = {}
    for package, folder in packages.items():
        for path in folder.rglob("*.py"):
            parts = [package, *path.relative_to(folder).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts.pop()
            files[".".join(parts)] = path
    return files


def import_graph(packages: dict[str, Path] = PACKAGES) -> dict[str, set[str]]:
    """Module -> the modules of ``packages`` it imports, anywhere in its file.

    ``from pkg import name`` is an edge to ``pkg.name`` when that is a module, else to ``pkg``.
    """
    files = module_files(packages)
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


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` as ``[a, b, ..., a]``, or None."""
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


def test_the_cycle_finder_finds_cycles():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_the_walk_sees_function_level_imports(tmp_path):
    (tmp_path / "__init__.py").write_text("")
    (tmp_path / "a.py").write_text("def f():\n    from pkg import b\n")
    (tmp_path / "b.py").write_text("from . import a\n")
    graph = import_graph({"pkg": tmp_path})
    assert graph["pkg.a"] == {"pkg.b"} and graph["pkg.b"] == {"pkg.a"}
    assert find_cycle(graph) == ["pkg.a", "pkg.b", "pkg.a"]


def test_no_import_cycle_in_any_package():
    graph = import_graph()
    for module in ("stl.syntax", "adversarial.cli", "adversarial.sweep.cli", "stl_adversarial_plugins.platoon"):
        assert graph[module], module  # the walk found the modules and their imports
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph) or [])


def test_layers_import_one_way():
    """stl knows nothing of the trainer; the trainer knows no plugin (plugins are found at run time)."""
    for module, imports in import_graph().items():
        if module.startswith("stl."):
            assert not any(m.split(".")[0] != "stl" for m in imports), (module, imports)
        if module.startswith("adversarial"):
            assert not any(m.startswith("stl_adversarial_plugins") for m in imports), (module, imports)


def test_one_did_you_mean():
    """Every did-you-mean of every package is stl._names's (one message style)."""
    users = []
    for name, path in module_files().items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef) and "did_you_mean" in node.name:
                assert name == "stl._names", f"{name} defines {node.name}"
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] + [getattr(node, "module", None) or ""]
                if "difflib" in names:
                    users.append(name)
    assert users == ["stl._names"]


def test_one_atomic_write():
    """Only stl._output renames a temporary file over an output (every other module calls it)."""
    users = set()
    for name, path in module_files().items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
                continue
            attr = node.func.attr
            # os.replace(a, b) and tempfile.mkstemp(), or path.replace(target) / .rename(target)
            one_path = len(node.args) == 1 and not node.keywords  # not dataclasses.replace(x, **kw)
            if attr == "mkstemp" or (attr in ("replace", "rename") and one_path):
                users.add(name)
            if attr == "replace" and getattr(node.func.value, "id", "") == "os":
                users.add(name)
    assert users == {"stl._output"}
