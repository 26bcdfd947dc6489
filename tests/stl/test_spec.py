"""Spec files: params, definitions, requirements, weights, round trip, errors with positions."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stl import (
    Requirement,
    Spec,
    SpecError,
    STLError,
    STLSyntaxError,
    UnknownNameError,
    parse,
    parse_spec,
)
from stl import syntax as S
from stl.spec import check_signals, load_spec, unknown_signal_error
from tests.stl.strategies import formulas

PLATOON = """\
# comments run to the end of the line
param dmin = 2, dmax = 10
param emax = 0.5 * dmin      # a constant expression of earlier params
safe := d >= dmin & d <= dmax               # a named formula, usable below
gap := d - dmin                             # a named expression
require distance: G[0,0.5](safe) weight 0.98
require energy:   G[0,0.5](e <= emax) weight 0.02
require margin: F[0, dmax] (gap > 1)
"""


def test_the_example_spec():
    spec = parse_spec(PLATOON, source="platoon.stl")
    assert spec.names == ("distance", "energy", "margin")
    assert spec.weights == {"distance": 0.98, "energy": 0.02, "margin": 1.0}
    assert spec.params == {"dmin": 2.0, "dmax": 10.0, "emax": 1.0}
    assert spec.signals == ("d", "e")
    assert spec.horizon == 10.0
    assert spec["distance"].formula == parse("G[0, 0.5](d >= 2 & d <= 10)")
    assert spec["energy"].formula == parse("G[0, 0.5](e <= 1)")
    assert spec["margin"].formula == parse("F[0, 10](d - 2 > 1)")
    assert (spec.source, spec.text) == ("platoon.stl", PLATOON)
    assert len(spec) == 3 and [r.name for r in spec] == list(spec.names)


def test_params_override_declared_values_and_their_dependents():
    spec = parse_spec(PLATOON, params={"dmin": 3})
    assert spec.params == {"dmin": 3.0, "dmax": 10.0, "emax": 1.5}
    assert spec["distance"].formula == parse("G[0, 0.5](d >= 3 & d <= 10)")


def test_overriding_an_undeclared_param_lists_the_declared_ones():
    with pytest.raises(UnknownNameError) as info:
        parse_spec(PLATOON, params={"dmax2": 3})
    err = info.value
    assert err.name == "dmax2" and err.known == ("dmin", "dmax", "emax")
    assert "cannot override parameter 'dmax2': the spec does not declare it" in err.message
    assert "(did you mean 'dmax'" in err.message
    assert "declared parameters: dmin, dmax, emax" in err.message


def test_spans_are_positions_in_the_file():
    spec = parse_spec(PLATOON)
    energy = spec["energy"].formula
    assert energy.span.line == 7 and energy.span.column == 19
    e = energy.arg.left
    assert (e.name, e.span.line, e.span.column) == ("e", 7, 28)
    # Signals inside an expanded definition point at the definition.
    d = spec["distance"].formula.arg.left.left
    assert (d.name, d.span.line, d.span.column) == ("d", 4, 9)


def test_round_trip_of_the_example():
    spec = parse_spec(PLATOON)
    again = parse_spec(str(spec))
    assert again == spec
    assert str(again) == str(spec)


_names = st.lists(
    st.sampled_from(["safe", "energy", "r1", "near_2", "_x", "Gx", "weights", "distance"]),
    min_size=1,
    max_size=4,
    unique=True,
)


def _stable(phi: S.Formula) -> S.Formula:
    """``phi`` read back through the parser until its printing no longer changes.

    The printer in stl/syntax.py writes Neg(Const(0)) and Const(-0) alike (see
    tests/stl/test_parser.py); a formula that went through the parser prints stably.
    """
    for _ in range(3):
        again = parse(str(phi))
        if again == phi:
            break
        phi = again
    return phi


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_names, st.data())
def test_printing_a_spec_parses_back(names, data):
    reqs = tuple(
        Requirement(
            n,
            _stable(data.draw(formulas(max_leaves=5))),
            data.draw(st.sampled_from([1.0, 0.5, 2.0, 0.02, 1e-3])),
        )
        for n in names
    )
    spec = Spec(reqs, {"kp": 1.5, "neg": -2.0})
    assert parse_spec(str(spec)) == spec


def test_comments_blank_lines_and_word_spellings():
    spec = parse_spec("\n\n# only a comment\n  require r :always[0:1](x > 0 and y < 1)  # trailing\n\n")
    assert spec["r"].formula == parse("G[0, 1](x > 0 & y < 1)")
    assert spec.params == {}


def test_statements_may_span_lines():
    spec = parse_spec("require r:\n    G[0, 1](x > 0)\n    & F y > 0\n  weight\n 2")
    assert spec["r"] == Requirement("r", parse("G[0, 1](x > 0) & F(y > 0)"), 2.0)


def test_definitions_can_use_earlier_definitions_and_params():
    spec = parse_spec("param k = 2\nu := x * k\nv := u + 1\nok := v > 0 & G(u < 5)\nrequire r: ok")
    assert spec["r"].formula == parse("(x * 2) + 1 > 0 & G(x * 2 < 5)")


def test_param_values_may_be_signed_or_inf():
    spec = parse_spec("param a = -2, b = inf, c = abs(a) / 4\nrequire r: G[0, b](x > a + c)")
    assert spec.params == {"a": -2.0, "b": math.inf, "c": 0.5}


# ---------------------------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------------------------

SPEC_ERRORS = [
    # text, error type, message (substring), line, column
    ("param a = 1\nparam a = 2\nrequire r: x > a", SpecError,
     "duplicate name 'a': already used for a parameter on line 1", 2, 7),
    ("s := x > 0\nrequire s: s", SpecError, "duplicate name 's': already used for a definition on line 1", 2, 9),
    ("require r: x > 0\nrequire r: x < 1", SpecError, "duplicate name 'r': already used for a requirement", 2, 9),
    ("require r: x > 0 weight 0", SpecError, "the weight of requirement 'r' must be a finite number > 0, got 0", 1, 25),
    ("param w = 2\nrequire r: x > 0 weight 1 - w", SpecError, "must be a finite number > 0, got -1", 2, 25),
    ("require r: x > 0 weight k", UnknownNameError,
     "the weight of requirement 'r' must be made of numbers and parameters, but 'k' is not a parameter", 1, 25),
    ("param a = 1, b = x + a\nrequire r: x > 0", UnknownNameError,
     "the value of parameter 'b' must be made of numbers and parameters, but 'x' is not a parameter", 1, 18),
    ("param a = b, b = 1\nrequire r: x > 0", UnknownNameError, "but 'b' is not a parameter", 1, 11),
    ("param a = x > 1\nrequire r: x > 0", STLSyntaxError,
     "expected an expression as the value of parameter 'a', found the formula 'x > 1'", 1, 11),
    ("gap := x - y\nrequire r: G(gap)", STLSyntaxError,
     "expected a formula as the operand of 'G', found 'gap', which is defined as an expression", 2, 14),
    ("ok := x > 0\nrequire r: ok + 1 > 0", STLSyntaxError,
     "expected an expression as an operand of '+', found 'ok', which is defined as a formula", 2, 12),
    ("gap := x - y\nrequire r: gap", STLSyntaxError,
     "expected a formula in requirement 'r', found 'gap', which is defined as an expression", 2, 12),
    ("require r: x + 1", STLSyntaxError, "expected a formula in requirement 'r', found the expression 'x + 1'", 1, 12),
    ("param a = 1", SpecError, "the spec has no requirement", None, None),
    ("# nothing\n", SpecError, "the spec has no requirement", None, None),
    ("require: x > 0", STLSyntaxError, "unexpected ':'; expected a name", 1, 8),
    ("require r x > 0", STLSyntaxError, "unexpected name 'x'; expected ':'", 1, 11),
    ("require G: x > 0", STLSyntaxError, "unexpected keyword 'G'; expected a name ('G' is a reserved keyword", 1, 9),
    ("x = 1\nrequire r: x > 0", STLSyntaxError, "unexpected '='; expected ':='", 1, 3),
    ("param a := 1", STLSyntaxError, "unexpected ':='; expected '='", 1, 9),
    ("require r: G[2, 1](x > 0)", STLSyntaxError, "interval [2, 1] is empty", 1, 13),
    ("require r: x > 0\n  weight", STLSyntaxError, "unexpected end of input; expected an expression", 2, 9),
    ("require r: x > 0 )", STLSyntaxError, "unexpected ')'", 1, 18),
    ("param a = 1,\nrequire r: x > 0", STLSyntaxError, "unexpected keyword 'require'; expected a name", 2, 1),
]


@pytest.mark.parametrize("text,cls,message,line,column", SPEC_ERRORS, ids=[e[2][:40] for e in SPEC_ERRORS])
def test_spec_errors(text, cls, message, line, column):
    with pytest.raises(cls) as info:
        parse_spec(text, source="s.stl")
    err = info.value
    assert message in err.message
    assert (err.source, err.line, err.column) == ("s.stl", line, column)
    if line is not None:
        shown, caret = err.context().split("\n")
        assert shown == text.splitlines()[line - 1]
        assert caret == " " * (column - 1) + "^"


def test_a_requirement_weight_must_be_positive_when_built_in_code():
    with pytest.raises(SpecError, match="weight must be a finite number > 0"):
        Requirement("r", S.TrueF(), -1.0)


# ---------------------------------------------------------------------------------------------
# Signals, files
# ---------------------------------------------------------------------------------------------


def test_check_signals_raises_at_the_first_use_in_the_file():
    spec = parse_spec(PLATOON, source="platoon.stl")
    spec.check_signals(["d", "e", "v"])  # all there
    with pytest.raises(UnknownNameError) as info:
        spec.check_signals(["dd", "e"])
    err = info.value
    assert (err.name, err.line, err.column, err.source) == ("d", 4, 9, "platoon.stl")
    assert err.known == ("dd", "e")
    assert str(err) == (
        "platoon.stl:4:9: unknown signal 'd' (did you mean 'dd'?); available signals: dd, e"
    )
    assert err.context().splitlines()[1] == " " * 8 + "^"


def test_check_signals_of_one_formula():
    text = "G(x > 0) &\n  F(speed < 3)"
    with pytest.raises(UnknownNameError) as info:
        check_signals(parse(text), ["x", "sped"], text=text, source="<formula>")
    err = info.value
    assert (err.line, err.column) == (2, 5)
    assert "did you mean 'sped'?" in err.message
    check_signals(parse(text), ["x", "speed"])


def test_unknown_signal_error_without_a_position():
    with pytest.raises(UnknownNameError, match=r"^unknown signal 'q'; available signals: none$"):
        unknown_signal_error("q", [])


def test_unknown_requirement_name():
    with pytest.raises(UnknownNameError, match="did you mean 'energy'"):
        parse_spec(PLATOON)["energi"]


def test_load_spec_reads_a_file_and_names_it(tmp_path):
    path = tmp_path / "platoon.stl"
    path.write_text(PLATOON)
    spec = load_spec(path, params={"dmax": 12})
    assert spec.source == str(path) and spec.params["dmax"] == 12.0
    path.write_text("require r: x >")
    with pytest.raises(STLSyntaxError) as info:
        load_spec(path)
    assert str(info.value).startswith(f"{path}:1:15: unexpected end of input")


def test_load_spec_missing_file_is_a_clear_error(tmp_path):
    missing = tmp_path / "nope.stl"
    with pytest.raises(STLError, match="spec file not found") as info:
        load_spec(missing)
    assert info.value.source == str(missing)
    with pytest.raises(STLError, match="is a directory"):
        load_spec(tmp_path)


def test_robustness_smoke():
    import numpy as np

    spec = parse_spec("require hi: x > 0\nrequire lo: G[0, 1](x < 2) weight 2")
    rob = spec.robustness({"x": np.array([1.0, 3.0, 1.0])}, dt=1.0)
    assert list(rob) == ["hi", "lo"]
    assert rob["hi"].tolist() == [1.0, 3.0, 1.0]
    assert rob["lo"].shape == (3,)
