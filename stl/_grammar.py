"""The LALR parser of ``stl/grammar.lark``, loaded from precomputed tables when they are current.

Building the LALR tables costs about 60 ms of CPU, a large share of a short ``stl check``. The
tables are therefore kept next to the grammar as JSON (``grammar_tables.json``: data, never a
pickle, never code), stamped with the SHA-256 of the grammar text and the Lark version that
built them. :func:`parser` uses them only when both stamps match and builds the parser from
the grammar otherwise (an edited grammar or another Lark version is slower, never wrong).
After editing the grammar, refresh the file with ``make grammar`` (a test fails until then).

Example:
    >>> parser().parse("x > 1", start="formula").data
    'compare'
"""

from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path
from typing import Any

import lark
from lark import Lark

__all__ = ["build", "parser", "tables_current"]

GRAMMAR = "grammar.lark"
TABLES = "grammar_tables.json"
OPTIONS: dict[str, Any] = {
    "parser": "lalr",
    "lexer": "basic",
    "start": ["formula", "spec"],
    "propagate_positions": True,
    "maybe_placeholders": True,
}


def _read(name: str) -> str:
    # Next to this file (the package is installed as files); importlib.resources, which also
    # reads zipped packages, costs more to import than the tables save.
    try:
        return Path(__file__).with_name(name).read_text(encoding="utf-8")
    except OSError:
        from importlib import resources

        return resources.files("stl").joinpath(name).read_text(encoding="utf-8")


def _grammar_text() -> str:
    return _read(GRAMMAR)


def _stamp(text: str) -> dict[str, str]:
    return {"grammar_sha256": hashlib.sha256(text.encode("utf-8")).hexdigest(), "lark": lark.__version__}


def build(text: str | None = None) -> Lark:
    """The parser built from the grammar text (the slow path, and the tables' source)."""
    return Lark(_grammar_text() if text is None else text, **OPTIONS)


def _int_keys(obj: dict[str, Any]) -> dict[Any, Any]:
    # JSON object keys are strings; Lark's tables index states, tokens and memo entries by
    # int. No grammar name is all digits, so a digit-only key was an int.
    return {(int(k) if k.isdigit() else k): v for k, v in obj.items()}


def _load(text: str) -> Lark | None:
    """The parser from the stored tables, or ``None`` if they are missing or stale."""
    try:
        raw = _read(TABLES)
    except OSError:
        return None
    stored = json.loads(raw, object_hook=_int_keys)
    if stored.get("stamp") != _stamp(text):
        return None
    from lark.grammar import Rule
    from lark.lexer import TerminalDef
    from lark.utils import SerializeMemoizer

    memo = SerializeMemoizer.deserialize(stored["memo"], {"Rule": Rule, "TerminalDef": TerminalDef}, {})
    # Lark's own entry point for serialized parsers (its standalone generator uses it).
    return Lark._load_from_dict(stored["data"], memo)


def tables_current() -> bool:
    """True if ``grammar_tables.json`` matches the grammar and the installed Lark."""
    return _load(_grammar_text()) is not None


@functools.lru_cache(maxsize=1)
def parser() -> Lark:
    """The parser, built once per process: from the stored tables if current, else the grammar."""
    text = _grammar_text()
    return _load(text) or build(text)


def _tables_json(text: str) -> str:
    from lark.grammar import Rule
    from lark.lexer import TerminalDef

    data, memo = build(text).memo_serialize([TerminalDef, Rule])
    return json.dumps({"stamp": _stamp(text), "data": data, "memo": memo}, sort_keys=True) + "\n"


def main() -> int:
    """Rewrite ``stl/grammar_tables.json`` from ``stl/grammar.lark`` (run after editing it)."""
    from stl._output import atomic_write

    content = _tables_json(_grammar_text())
    target = Path(__file__).with_name(TABLES)
    atomic_write(target, lambda tmp: Path(tmp).write_text(content, encoding="utf-8"), what="tables")
    print(f"wrote {target} (lark {lark.__version__})")
    return 0
