"""The package's own structure: layers, one implementation of each shared idea.

No import cycle: tests/test_structure.py (every package).
"""

from __future__ import annotations

import ast
from pathlib import Path

import stl
from stl import syntax as S
from stl.backends import numpy as numpy_backend
from tests.test_structure import import_graph, module_files

ROOT = Path(stl.__file__).resolve().parent


def _import_graph() -> dict[str, set[str]]:
    return import_graph({"stl": ROOT})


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
    for name, path in module_files({"stl": ROOT}).items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef):
                defined.setdefault(node.name.lstrip("_"), []).append(name)
    assert defined["did_you_mean"] == ["stl._names"]
    assert defined["atomic_write"] == ["stl._output"]
    assert "check_time" in defined and defined["check_time"] == ["stl.backends._inputs"]
