"""The formula parser: round trip, precedence, spellings, spans and every error message."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import HealthCheck, given, settings

from stl import STLSyntaxError, UnknownNameError, parse
from stl import syntax as S
from stl.errors import STLError
from stl.parser import KEYWORDS, parse_expr
from tests.stl.strategies import any_expressions, formulas

x, y, z = S.Var("x"), S.Var("y"), S.Var("z")


def gt(v: S.Expr, c: float = 0.0) -> S.Compare:
    return S.Compare(">", v, S.Const(c))


a, b, c = gt(x), gt(y), gt(z)

# ---------------------------------------------------------------------------------------------
# Round trip
# ---------------------------------------------------------------------------------------------

# stl/syntax.py prints Neg(Const(1)) and Const(-1) alike, as "-1"; the parser reads "-1" as the
# number. While the printer cannot tell them apart, compare modulo that one folding; once it
# prints "-(1)" for the negation, the comparison below is exact.
_NEG_CONST_AMBIGUOUS = str(S.Neg(S.Const(1.0))) == str(S.Const(-1.0))


def _fold_negated_constants(node: S.Node) -> S.Node:
    if isinstance(node, S.Neg) and isinstance(node.arg, S.Const) and node.arg.value >= 0:
        return S.Const(-node.arg.value)
    kids = {
        f.name: _fold_negated_constants(getattr(node, f.name))
        for f in dataclasses.fields(node)
        if isinstance(getattr(node, f.name), S.Node)
    }
    return dataclasses.replace(node, **kids) if kids else node


def _expected(phi: S.Formula) -> S.Node:
    return _fold_negated_constants(phi) if _NEG_CONST_AMBIGUOUS else phi


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formulas(max_leaves=10, equality=True))
def test_printing_parses_back_to_an_equal_formula(phi):
    assert parse(str(phi)) == _expected(phi)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formulas(max_leaves=10, equality=True, extended=True, value_steps=True))
def test_printing_round_trip_extended_operators(phi):
    """xor, prev, next, rise, fall and the functions print and parse back (issue 13)."""
    assert parse(str(phi)) == _expected(phi)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(any_expressions(max_leaves=8))
def test_function_expressions_round_trip(node):
    assert parse_expr(str(node)) == _expected(node)


@pytest.mark.parametrize(
    "text, message",
    [
        ("foo(x) > 1", "unknown function 'foo'"),
        ("mx(x, y) > 1", "unknown function 'mx' (did you mean 'max'"),
        ("pow(x) > 1", "'pow' takes 2 arguments, got 1"),
        ("prev(x > 0, y > 0)", "'prev' takes 1 argument, got 2"),
        ("sqrt(x > 1) > 0", "expected an expression as an argument of 'sqrt'"),
        ("rise(x) ", "expected a formula as the argument of 'rise'"),
        ("prev(x) ", "expected a formula, found the expression 'prev(x)'"),
        ("G(prev(x))", "expected a formula as the operand of 'G', found the expression 'prev(x)'"),
        ("x > 0 xor y", "expected a formula as an operand of 'xor'"),
        ("G[0, log(-1)](x > 0)", "log(-1) is undefined"),
        ("(x > 1) ** 2 > 0", "expected an expression as an operand of '**', found the formula"),
        ("x ** (y > 0) > 0", "expected an expression as an operand of '**', found the formula"),
        ("x ** > 1", "unexpected '>'; expected an expression"),
        ("** x > 1", "unexpected '**'; expected a formula"),
        ("x *** 2 > 1", "unexpected '*'"),
        ("G[0, (-2) ** 0.5](x > 0)", "pow(-2, 0.5) is undefined"),
    ],
)
def test_call_errors(text, message):
    with pytest.raises(STLError) as info:
        parse(text)
    assert message in str(info.value)


def test_xor_precedence_and_names_that_are_functions():
    assert str(parse("a > 0 | b > 0 xor c > 0 & d > 0")) == "a > 0 | b > 0 xor c > 0 & d > 0"
    assert parse("a > 0 | b > 0 xor c > 0") == S.Or(
        parse("a > 0"), S.Xor(parse("b > 0"), parse("c > 0")))
    assert str(parse("(a > 0 | b > 0) xor c > 0")) == "(a > 0 | b > 0) xor c > 0"
    assert parse("next + max > log").signals == ("log", "max", "next")  # still signal names


@pytest.mark.parametrize(
    "node",
    [
        S.Const(-1.0),
        S.Neg(S.Const(-1.0)),
        S.Neg(S.Neg(x)),
        S.BinOp("-", x, S.Const(-2.0)),
        S.BinOp("*", S.Const(-2.0), S.Neg(y)),
        S.BinOp("-", x, S.BinOp("-", y, z)),
        S.BinOp("/", S.BinOp("/", x, y), z),
        S.Const(1e20),
        S.Const(1.5e-7),
        S.Const(math.inf),
        S.Abs(S.Neg(x)),
    ],
    ids=str,
)
def test_expression_round_trip(node):
    assert parse_expr(str(node)) == node


# ---------------------------------------------------------------------------------------------
# Precedence, associativity, spellings
# ---------------------------------------------------------------------------------------------

G, F, H = S.Always, S.Eventually, S.Historically

PRECEDENCE = [
    # text, AST
    ("x + y * z > 0", gt(S.BinOp("+", x, S.BinOp("*", y, z)))),
    ("x - y - z > 0", gt(S.BinOp("-", S.BinOp("-", x, y), z))),
    ("x / y / z > 0", gt(S.BinOp("/", S.BinOp("/", x, y), z))),
    ("-x * y > 0", gt(S.BinOp("*", S.Neg(x), y))),
    ("- -x > 0", gt(S.Neg(S.Neg(x)))),
    ("(x + y) * z > 0", gt(S.BinOp("*", S.BinOp("+", x, y), z))),
    ("abs(x - y) > 0", gt(S.Abs(S.BinOp("-", x, y)))),
    ("-2 > x", S.Compare(">", S.Const(-2.0), x)),
    ("-(2) > x", S.Compare(">", S.Neg(S.Const(2.0)), x)),
    ("x > -y", S.Compare(">", x, S.Neg(y))),
    ("x<-1", S.Compare("<", x, S.Const(-1.0))),
    ("!x > 0", S.Not(a)),
    ("G x > 0", G(a)),
    ("G x > 0 & y > 0", S.And(G(a), b)),
    ("!x > 0 & y > 0", S.And(S.Not(a), b)),
    ("! G F x > 0", S.Not(G(F(a)))),
    ("!x > 0 U y > 0", S.Until(S.Not(a), b)),
    ("G x > 0 U F y > 0", S.Until(G(a), F(b))),
    ("x > 0 U y > 0 & z > 0", S.And(S.Until(a, b), c)),
    ("x > 0 S[1, 2] y > 0 | z > 0", S.Or(S.Since(a, b, S.Interval(1.0, 2.0)), c)),
    ("x > 0 & y > 0 | z > 0", S.Or(S.And(a, b), c)),
    ("x > 0 | y > 0 & z > 0", S.Or(a, S.And(b, c))),
    ("x > 0 & y > 0 & z > 0", S.And(S.And(a, b), c)),
    ("x > 0 | y > 0 | z > 0", S.Or(S.Or(a, b), c)),
    ("x > 0 -> y > 0 -> z > 0", S.Implies(a, S.Implies(b, c))),
    ("(x > 0 -> y > 0) -> z > 0", S.Implies(S.Implies(a, b), c)),
    ("x > 0 | y > 0 -> z > 0", S.Implies(S.Or(a, b), c)),
    ("x > 0 -> y > 0 <-> z > 0", S.Iff(S.Implies(a, b), c)),
    ("x > 0 <-> (y > 0 <-> z > 0)", S.Iff(a, S.Iff(b, c))),
    ("G[1, 2](x > 0)", G(a, S.Interval(1.0, 2.0))),
    ("G[1:2](x > 0)", G(a, S.Interval(1.0, 2.0))),
    ("F[0, inf] x > 0", F(a)),
    ("F(x > 0)", F(a, S.Interval(0.0, math.inf))),
    ("H[0.5, 1e1] x > 0", H(a, S.Interval(0.5, 10.0))),
    ("O[2, inf](x > 0)", S.Once(a, S.Interval(2.0, math.inf))),
    ("G((x > 0))", G(a)),
    ("((x)) > ((0))", a),
    ("true & !false", S.And(S.TrueF(), S.Not(S.FalseF()))),
    ("x + inf > 0", gt(S.BinOp("+", x, S.Const(math.inf)))),
    ("Gx > 0", gt(S.Var("Gx"))),
    ("always_on > 0", gt(S.Var("always_on"))),
    ("G[0, 2 * k] x > 0", G(a, S.Interval(0.0, 6.0))),
    ("x > k # a comment\n", gt(x, 3.0)),
    # ** is pow, right-associative, tighter than a unary minus on its left (as in Python).
    ("x ** 2 > 0", gt(S.Func2("pow", x, S.Const(2.0)))),
    ("-x ** 2 > 0", gt(S.Neg(S.Func2("pow", x, S.Const(2.0))))),
    ("(-x) ** 2 > 0", gt(S.Func2("pow", S.Neg(x), S.Const(2.0)))),
    ("-2 ** 2 > 0", gt(S.Neg(S.Func2("pow", S.Const(2.0), S.Const(2.0))))),
    ("x ** -y > 0", gt(S.Func2("pow", x, S.Neg(y)))),
    ("x ** - - y > 0", gt(S.Func2("pow", x, S.Neg(S.Neg(y))))),
    ("x ** y ** z > 0", gt(S.Func2("pow", x, S.Func2("pow", y, z)))),
    ("(x ** y) ** z > 0", gt(S.Func2("pow", S.Func2("pow", x, y), z))),
    ("x * y ** z > 0", gt(S.BinOp("*", x, S.Func2("pow", y, z)))),
    ("x ** y * z > 0", gt(S.BinOp("*", S.Func2("pow", x, y), z))),
    ("x ** y / z > 0", gt(S.BinOp("/", S.Func2("pow", x, y), z))),
    ("x**2+1 > 0", gt(S.BinOp("+", S.Func2("pow", x, S.Const(2.0)), S.Const(1.0)))),
    ("abs(x) ** 2 > 0", gt(S.Func2("pow", S.Abs(x), S.Const(2.0)))),
    ("G[0, 2 ** k] x > 0", G(a, S.Interval(0.0, 8.0))),
]


@pytest.mark.parametrize("text,expected", PRECEDENCE, ids=[t for t, _ in PRECEDENCE])
def test_precedence_and_associativity(text, expected):
    assert parse(text, params={"k": 3}) == expected


SPELLINGS = [
    ("!x > 0", "not x > 0"),
    ("x > 0 & y > 0", "x > 0 and y > 0"),
    ("x > 0 | y > 0", "x > 0 or y > 0"),
    ("x > 0 -> y > 0", "x > 0 implies y > 0"),
    ("x > 0 <-> y > 0", "x > 0 iff y > 0"),
    ("G[0, 1](x > 0)", "always[0:1](x > 0)"),
    ("F[0, 1](x > 0)", "eventually[0:1](x > 0)"),
    ("H[0, 1](x > 0)", "historically[0:1](x > 0)"),
    ("O[0, 1](x > 0)", "once[0:1](x > 0)"),
    ("x > 0 U[0, 1] y > 0", "x > 0 until[0:1] y > 0"),
    ("x > 0 S[0, 1] y > 0", "x > 0 since[0:1] y > 0"),
    ("G F x > 0 & !y > 0", "always eventually x > 0 and not y > 0"),
]


@pytest.mark.parametrize("symbol,word", SPELLINGS, ids=[w for _, w in SPELLINGS])
def test_symbol_and_word_spellings_are_equal(symbol, word):
    assert parse(symbol) == parse(word)


def test_params_become_constants_and_other_names_signals():
    phi = parse("G(d >= dmin & v < vmax)", params={"dmin": 2, "vmax": 30.5})
    assert phi.signals == ("d", "v")
    assert phi == G(S.And(S.Compare(">=", S.Var("d"), S.Const(2.0)), S.Compare("<", S.Var("v"), S.Const(30.5))))


def test_spans_are_one_based_and_inclusive():
    phi = parse("x > 0 &\n  G[0, 1](yy <= 2)")
    assert phi.span == S.Span(1, 1, 2, 18)
    always = phi.right
    assert always.span == S.Span(2, 3, 2, 18)
    assert always.arg.left.span == S.Span(2, 11, 2, 12)  # "yy"


def test_reserved_words_are_not_names():
    for word in sorted(KEYWORDS - {"inf"}):
        with pytest.raises(STLSyntaxError):
            parse(f"x + {word} > 0")
        assert parse(f"{word}_1 > 0") == gt(S.Var(f"{word}_1"))


def test_parse_expr_rejects_a_formula():
    with pytest.raises(STLSyntaxError, match="expected an expression, found the formula 'x > 1'"):
        parse_expr("x > 1")


def test_bad_param_value():
    with pytest.raises(STLError, match="parameter 'k' must be a number, got 'a'"):
        parse("x > k", params={"k": "a"})


# ---------------------------------------------------------------------------------------------
# Errors: message, position and caret
# ---------------------------------------------------------------------------------------------

ERRORS = [
    # text, message (a substring), line, column
    ("", "unexpected end of input; expected a formula", 1, 1),
    ("G(x > 0", "unexpected end of input; expected ')'", 1, 8),
    ("x > 0 &", "unexpected end of input; expected a formula", 1, 8),
    ("x >", "unexpected end of input; expected an expression", 1, 4),
    ("x + G > 0", "unexpected keyword 'G'; expected an expression ('G' is a reserved keyword", 1, 5),
    ("x = 1", "unexpected '='; expected end of input or an operator (did you mean '=='?)", 1, 3),
    ("x > 0 y", "unexpected name 'y'; expected end of input or an operator", 1, 7),
    ("x >= 1 )", "unexpected ')'", 1, 8),
    ("x $ 1", "unexpected character '$'", 1, 3),
    ("x < y < z", "unexpected '<'", 1, 7),
    ("x > 0 U y > 0 U z > 0", "unexpected keyword 'U'", 1, 15),
    ("x > 0 <-> y > 0 <-> z > 0", "unexpected '<->'", 1, 17),
    ("G[0 1](x > 0)", "unexpected number '1'; expected ',', ':' or an operator", 1, 5),
    ("G[0, 1(x > 0)", "unexpected '('; expected ']' or an operator", 1, 7),
    ("abs x > 0", "unexpected name 'x'; expected '('", 1, 5),
    ("G[5, 1](x > 0)", "interval [5, 1] is empty", 1, 2),
    ("x > 0 &\n  F[0, -1](x > 0)", "interval [0, -1] has a negative bound", 2, 4),
    ("G[inf, inf](x > 0)", "lower bound of interval [inf, inf] must be finite", 1, 2),
    ("G[0, T](x > 0)", "an interval bound must be made of numbers and parameters, but 'T' is not", 1, 6),
    ("G[0, 1/0](x > 0)", "division by zero in an interval bound", 1, 6),
    ("G[0, x > 1](x > 0)", "unexpected '>'; expected ']' or an operator", 1, 8),
    ("G[0, (x > 1)](x > 0)", "expected an expression as an interval bound, found the formula 'x > 1'", 1, 7),
    ("x + 1", "expected a formula, found the expression 'x + 1' (compare it with something, e.g. 'x + 1 > 0')", 1, 1),
    ("G(x)", "expected a formula as the operand of 'G', found the expression 'x'", 1, 3),
    ("x > 0 &  y", "expected a formula as an operand of '&', found the expression 'y'", 1, 10),
    ("!(x - 1)", "expected a formula as the operand of '!', found the expression 'x - 1'", 1, 3),
    ("x > 0 U y", "expected a formula as an operand of 'U'", 1, 9),
    ("x + (y > 0) > 1", "expected an expression as an operand of '+', found the formula 'y > 0'", 1, 6),
    ("abs(true) > 0", "expected an expression as the argument of 'abs', found the formula 'true'", 1, 5),
    ("-(x > 0) > 1", "expected an expression as the operand of unary '-'", 1, 3),
    # Unary operators bind looser than comparisons: this is G((F(x > 0)) <= 1).
    ("G(F(x > 0)) <= 1", "expected an expression as an operand of '<=', found the formula 'F(x > 0)'", 1, 3),
    ("x > 0 ->\n\n   (y > 0", "unexpected end of input; expected ')'", 3, 10),
]


@pytest.mark.parametrize("text,message,line,column", ERRORS, ids=[e[0] or "<empty>" for e in ERRORS])
def test_error_messages_and_positions(text, message, line, column):
    with pytest.raises(STLError) as info:
        parse(text, source="f.stl")
    err = info.value
    assert message in err.message
    assert (err.line, err.column, err.source) == (line, column, "f.stl")
    assert str(err).startswith(f"f.stl:{line}:{column}: ")
    assert "\n" not in str(err)
    shown, caret = err.context().split("\n")
    assert shown == text.splitlines()[line - 1] if text else shown == ""
    assert caret == " " * (column - 1) + "^"


def test_interval_bound_error_is_an_unknown_name_with_suggestions():
    with pytest.raises(UnknownNameError) as info:
        parse("G[0, horizn](x > 0)", params={"horizon": 5})
    assert info.value.name == "horizn" and info.value.known == ("horizon",)
    assert "did you mean 'horizon'?" in info.value.message


def test_syntax_error_lists_expected_tokens_readably():
    with pytest.raises(STLSyntaxError) as info:
        parse("G[0, 1")
    assert "']'" in info.value.expected
    assert all(not e.isupper() for e in info.value.expected)  # no raw terminal names like RSQB


def test_errors_do_not_chain_lark_exceptions():
    with pytest.raises(STLSyntaxError) as info:
        parse("G(x > 0) )")
    assert info.value.__cause__ is None and info.value.__suppress_context__


def test_keywords_list_matches_the_grammar():
    from lark.lexer import PatternStr

    from stl.parser import _lark

    words = {
        t.pattern.value
        for t in _lark().terminals
        if isinstance(t.pattern, PatternStr) and t.pattern.value.isalpha()
    }
    assert words == KEYWORDS
