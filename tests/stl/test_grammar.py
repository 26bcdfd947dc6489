"""The stored LALR tables (stl/grammar_tables.json): current, and parsing exactly as a fresh build."""

from __future__ import annotations

import json
from importlib import resources

import lark
import pytest
from hypothesis import HealthCheck, given, settings

from stl import STLError, _grammar, parse, parse_spec, parser
from tests.stl.cases import BAD_INPUTS, CASES
from tests.stl.strategies import formulas

STORED = json.loads(resources.files("stl").joinpath(_grammar.TABLES).read_text())
SAME_LARK = STORED["stamp"]["lark"] == lark.__version__

# Texts that do not parse, one per kind of message (unexpected token, character, end of input).
BAD_TEXTS = ["G(x > 0) )", "x > ", "x >> 1", "G[0,](x > 0)", "x $ 1", "F", "a U b U c", "(x > 1"]
SPEC_TEXTS = [
    resources.files("stl_adversarial_plugins.specs").joinpath(name).read_text()
    for name in ("platoon.stl", "cartpole.stl", "platoon-energy.stl", "platoon-n.stl")
]


def test_tables_are_stamped_with_the_current_grammar():
    # Fails after an edit of stl/grammar.lark until `make grammar` is run.
    assert STORED["stamp"]["grammar_sha256"] == _grammar._stamp(_grammar._grammar_text())["grammar_sha256"]


def test_parser_uses_the_tables_exactly_when_current():
    assert _grammar.tables_current() is SAME_LARK
    assert _grammar._load(_grammar._grammar_text() + "\n// edited\n") is None


@pytest.fixture(scope="module")
def built():
    return _grammar.build()


def _outcome(text: str, start: str = "formula") -> object:
    try:
        return (parse if start == "formula" else parse_spec)(text)
    except STLError as err:
        return type(err).__name__, str(err)


def _both(monkeypatch, built, text: str, start: str = "formula") -> tuple[object, object]:
    stored = _outcome(text, start)
    with monkeypatch.context() as m:
        m.setattr(parser, "_lark", lambda: built)
        fresh = _outcome(text, start)
    return stored, fresh


@pytest.mark.skipif(not SAME_LARK, reason="the stored tables are for another Lark (then unused)")
def test_stored_tables_parse_like_a_fresh_build(monkeypatch, built):
    texts = [c.formula for c in CASES] + [b.formula for b in BAD_INPUTS] + BAD_TEXTS
    for text in texts:
        stored, fresh = _both(monkeypatch, built, text)
        assert stored == fresh, text
    for text in SPEC_TEXTS + ["require a: x >", "param = 1"]:
        stored, fresh = _both(monkeypatch, built, text, "spec")
        assert stored == fresh, text


@pytest.mark.skipif(not SAME_LARK, reason="the stored tables are for another Lark (then unused)")
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(formulas(extended=True, equality=True, value_steps=True))
def test_stored_tables_parse_random_formulas_like_a_fresh_build(monkeypatch, built, phi):
    stored, fresh = _both(monkeypatch, built, str(phi))
    assert stored == fresh
