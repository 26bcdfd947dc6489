"""Text -> AST: the Lark grammar (``stl/grammar.lark``), one small Transformer, clear errors.

The grammar has one precedence ladder shared by formulas and expressions (see the grammar's
header); the transformer builds :mod:`stl.syntax` nodes with their :class:`~stl.syntax.Span`,
resolves names (parameters become :class:`~stl.syntax.Const`, spec definitions are expanded,
every other name is a signal :class:`~stl.syntax.Var`) and checks that formulas and expressions
are used where each is expected.

Every Lark exception is converted here into an :class:`~stl.errors.STLSyntaxError` (or an
:class:`~stl.errors.UnknownNameError`) with ``line``, ``column``, the ``text`` and a message
that says what was found and what was expected.

Example:
    >>> str(parse("always[0:5] (speed <= vmax) and not F x > 1", params={"vmax": 30}))
    'G[0, 5](speed <= 30) & !(F(x > 1))'
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from lark import Token, Transformer_NonRecursive, Tree, v_args
from lark.exceptions import (
    LarkError,
    UnexpectedCharacters,
    UnexpectedInput,
    UnexpectedToken,
    VisitError,
)
from lark.lexer import PatternStr

from stl import syntax as S
from stl._functions import apply_scalar
from stl._grammar import parser as _lark
from stl._names import KEYWORDS, check_name, did_you_mean
from stl._output import exact as _num
from stl.errors import STLError, STLSyntaxError, UnknownNameError

__all__ = ["KEYWORDS", "parse", "parse_expr"]

# What a terminal "is", for messages; string terminals are shown as their text instead.
_REGEX_NAMES = {
    "NAME": "a name",
    "NUMBER": "a number",
    "CMP_OP": "a comparison",
    "ADD_OP": "'+' or '-'",
    "MUL_OP": "'*' or '/'",
    "$END": "end of input",
}
# Tokens that can start an operand (an expression, or an atom of a formula).
_OPERAND_START = {"NUMBER", "NAME", "INF", "ADD_OP", "LPAR", "ABS", "TRUE", "FALSE"}
# Tokens that can only start a formula (prefix operators).
_PREFIX = {"!", "not", "G", "always", "F", "eventually", "H", "historically", "O", "once"}
# Infix operators (after a complete operand).
_INFIX = {"<->", "iff", "->", "implies", "|", "or", "xor", "&", "and", "U", "until", "S", "since", "**"}
_INFIX_TERMINALS = {"CMP_OP", "ADD_OP", "MUL_OP"}


def parse(
    text: str, params: Mapping[str, float] | None = None, *, source: str = "<formula>"
) -> S.Formula:
    """Parse one STL formula.

    Args:
        text: the formula, e.g. ``"G[0,10](d >= dmin) & F x > 0"`` (grammar in
            ``docs/stl-language.md``).
        params: names to replace by numbers; every other name is a signal.
        source: name of the input, used in error messages.

    Returns:
        the formula's AST; ``parse(str(phi)) == phi``.

    Raises:
        STLSyntaxError: the text does not parse, an interval is invalid, or an expression stands
            where a formula is expected (or the reverse); ``line``/``column`` point at it.
        UnknownNameError: an interval bound names something that is not a parameter.
        STLError: a parameter value is not a number.

    Example:
        >>> phi = parse("G[0, 2](x < c)", params={"c": 1.5})
        >>> phi
        Always(arg=Compare(op='<', left=Var(name='x'), right=Const(value=1.5)), interval=Interval(lo=0.0, hi=2.0))
    """
    env = {k: S.Const(v) for k, v in _param_values(params, source).items()}
    tree = _tree(text, "formula", source)
    return _build(tree, env, text=text, source=source, expect="formula")


def parse_expr(
    text: str, params: Mapping[str, float] | None = None, *, source: str = "<expression>"
) -> S.Expr:
    """Parse one arithmetic expression (over signals, parameters and numbers).

    Args:
        text: the expression, e.g. ``"abs(x - y) / 2"``.
        params: names to replace by numbers; every other name is a signal.
        source: name of the input, used in error messages.

    Returns:
        the expression's AST.

    Raises:
        STLSyntaxError: the text does not parse or is a formula.

    Example:
        >>> str(parse_expr("-(x + 1) * k", params={"k": 2}))
        '-(x + 1) * 2'
    """
    env = {k: S.Const(v) for k, v in _param_values(params, source).items()}
    tree = _tree(text, "formula", source)
    return _build(tree, env, text=text, source=source, expect="expression")


# ---------------------------------------------------------------------------------------------
# Package-internal entry points (used by stl.spec)
# ---------------------------------------------------------------------------------------------


def _param_values(params: Mapping[str, Any] | None, source: str) -> dict[str, float]:
    """``params`` as floats; a value that is not a number is an error naming the parameter."""
    out: dict[str, float] = {}
    for name, value in (params or {}).items():
        try:
            check_name(str(name), "parameter")
        except STLError as err:
            raise STLError(err.message, source=source) from None
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise STLError(f"parameter '{name}' must be a number, got {value!r}", source=source) from None
        if math.isnan(number):
            raise STLError(f"parameter '{name}' must be a number, got nan", source=source)
        out[str(name)] = number
    return out


def _tree(text: str, start: str, source: str) -> Tree:
    """Lark parse tree of ``text`` from rule ``start``; Lark errors become STLSyntaxError."""
    if not isinstance(text, str):
        raise TypeError(f"expected the text to parse as a str, got {type(text).__name__}")
    try:
        return _lark().parse(text, start=start)
    except UnexpectedInput as err:
        raise _syntax_error(err, text, source) from None
    except LarkError as err:  # pragma: no cover - other Lark failures are bugs; still one line
        raise STLSyntaxError(str(err), source=source, text=text) from None


def _build(
    tree: Tree | Token,
    env: Mapping[str, S.Node],
    *,
    text: str,
    source: str,
    expect: str | None,
    role: str = "",
    what: str = "",
) -> Any:
    """AST of a (sub)tree; ``env`` maps names to nodes (params as Const, spec definitions).

    ``expect`` is ``"formula"``, ``"expression"``, ``"constant"`` (the value of an expression
    of numbers and parameters, a float) or None (either kind); ``role`` says where the result
    goes, for the message when it is of the wrong kind ("as the weight"); ``what`` names a
    constant in messages ("the weight of 'safe'").
    """
    builder = _Builder(env, text, source)
    try:
        node = builder.transform(tree)
    except VisitError as err:
        if isinstance(err.orig_exc, STLError):
            raise err.orig_exc from None
        raise
    if isinstance(node, S.Node):
        depth = node.nesting
        if depth > S.MAX_NESTING:
            span = node.span
            raise STLSyntaxError(
                f"formula nested too deeply: {depth} levels, at most {S.MAX_NESTING} "
                "(flat chains such as 'a & b & c' do not count)",
                source=source,
                line=span.line if span else None,
                column=span.column if span else None,
                text=text,
            )
    if expect == "formula":
        return builder.formula(node, role)
    if expect == "expression":
        return builder.expr(node, role)
    if expect == "constant":
        return builder.constant(builder.expr(node, role), what or "the value")
    return node


def _span(meta: Any) -> S.Span:
    return S.Span(meta.line, meta.column, meta.end_line, meta.end_column - 1)


def _token_span(tok: Token) -> S.Span:
    return S.Span(tok.line, tok.column, tok.end_line, tok.end_column - 1)


def _snippet(text: str, span: S.Span | None, fallback: S.Node) -> str:
    """The source text a node came from (one line, shortened), or its canonical text."""
    if span is not None:
        lines = text.splitlines()
        if 1 <= span.line <= span.end_line <= len(lines):
            if span.line == span.end_line:
                piece = lines[span.line - 1][span.column - 1 : span.end_column]
            else:
                chunk = [lines[span.line - 1][span.column - 1 :]]
                chunk += lines[span.line : span.end_line - 1]
                chunk.append(lines[span.end_line - 1][: span.end_column])
                piece = " ".join(s.strip() for s in chunk)
            if piece:
                return piece if len(piece) <= 40 else piece[:37] + "..."
    out = str(fallback)
    return out if len(out) <= 40 else out[:37] + "..."


@v_args(meta=True)
class _Builder(Transformer_NonRecursive):
    """Lark tree -> :mod:`stl.syntax` nodes, one method per aliased rule."""

    def __init__(self, env: Mapping[str, S.Node], text: str, source: str) -> None:
        super().__init__()
        self.env = env
        self.text = text
        self.source = source
        self._refs: dict[int, str] = {}  # id(node) -> the name it was expanded from

    # -- kind checks ---------------------------------------------------------------------------

    def _error(self, message: str, span: S.Span | None, cls: type[STLError] = STLSyntaxError, **kw):
        return cls(
            message,
            source=self.source,
            line=span.line if span else None,
            column=span.column if span else None,
            text=self.text,
            **kw,
        )

    def _describe(self, node: S.Node) -> str:
        kind = "formula" if isinstance(node, S.Formula) else "expression"
        name = self._refs.get(id(node))
        if name is not None:
            return f"'{name}', which is defined as {'a' if kind == 'formula' else 'an'} {kind}"
        return f"the {kind} '{_snippet(self.text, node.span, node)}'"

    def formula(self, node: S.Node, role: str = "") -> S.Formula:
        if isinstance(node, S.Formula):
            return node
        where = f" {role}" if role else ""
        hint = ""
        if self._refs.get(id(node)) is None:
            hint = f" (compare it with something, e.g. '{_snippet(self.text, node.span, node)} > 0')"
        raise self._error(f"expected a formula{where}, found {self._describe(node)}{hint}", node.span)

    def expr(self, node: S.Node, role: str = "") -> S.Expr:
        if isinstance(node, S.Expr):
            return node
        where = f" {role}" if role else ""
        raise self._error(f"expected an expression{where}, found {self._describe(node)}", node.span)

    # -- atoms ---------------------------------------------------------------------------------

    def const(self, meta, children):
        return S.Const(float(children[0]), span=_span(meta))

    def inf(self, meta, children):
        return S.Const(math.inf, span=_span(meta))

    def true_f(self, meta, children):
        return S.TrueF(span=_span(meta))

    def false_f(self, meta, children):
        return S.FalseF(span=_span(meta))

    def var(self, meta, children):
        name = str(children[0])
        span = _span(meta)
        if name in self.env:
            # The expansion takes the use's span, so that a kind error points at the use.
            node = dataclasses.replace(self.env[name], span=span)
            self._refs[id(node)] = name
            return node
        return S.Var(name, span=span)

    # -- expressions ---------------------------------------------------------------------------

    def neg(self, meta, children):
        op, arg = children
        arg = self.expr(arg, f"as the operand of unary '{op}'")
        if op == "+":
            return arg
        span = _span(meta)
        # "-3" is the number -3 (that is how Const(-3) prints); "-(3)" stays a negation.
        if (
            isinstance(arg, S.Const)
            and id(arg) not in self._refs
            and arg.span is not None
            and (arg.span.end_line, arg.span.end_column) == (span.end_line, span.end_column)
        ):
            return S.Const(-arg.value, span=span)
        return S.Neg(arg, span=span)

    def bin_op(self, meta, children):
        left, op, right = children
        role = f"as an operand of '{op}'"
        return S.BinOp(str(op), self.expr(left, role), self.expr(right, role), span=_span(meta))

    def power(self, meta, children):
        # "a ** b" is another spelling of pow(a, b): one node, one evaluation, one domain error.
        left, right = children
        role = "as an operand of '**'"
        return S.Func2("pow", self.expr(left, role), self.expr(right, role), span=_span(meta))

    def abs(self, meta, children):
        return S.Abs(self.expr(children[0], "as the argument of 'abs'"), span=_span(meta))

    # -- formulas ------------------------------------------------------------------------------

    def compare(self, meta, children):
        left, op, right = children
        role = f"as an operand of '{op}'"
        return S.Compare(str(op), self.expr(left, role), self.expr(right, role), span=_span(meta))

    def not_(self, meta, children):
        return S.Not(self.formula(children[0], "as the operand of '!'"), span=_span(meta))

    def _logic(self, cls, symbol, meta, children):
        role = f"as an operand of '{symbol}'"
        left, right = children
        return cls(self.formula(left, role), self.formula(right, role), span=_span(meta))

    def and_(self, meta, children):
        return self._logic(S.And, "&", meta, children)

    def or_(self, meta, children):
        return self._logic(S.Or, "|", meta, children)

    def implies(self, meta, children):
        return self._logic(S.Implies, "->", meta, children)

    def iff(self, meta, children):
        return self._logic(S.Iff, "<->", meta, children)

    def xor(self, meta, children):
        return self._logic(S.Xor, "xor", meta, children)

    # -- calls: functions of expressions, prev/next of either, rise/fall of formulas --------

    _STEPS = {"prev": S.Prev, "next": S.Next, "rise": S.Rise, "fall": S.Fall}

    def call(self, meta, children):
        name_tok, *args = children
        name, span = str(name_tok), _span(meta)
        step = self._STEPS.get(name)
        arity = 1 if step is not None else S.FUNCTIONS.get(name)
        if arity is None:
            known = tuple(sorted([*S.FUNCTIONS, *self._STEPS]))
            raise self._error(
                f"unknown function '{name}'" + (did_you_mean(name, known) or
                                                 f" (known: {', '.join(known)})"),
                _token_span(name_tok), UnknownNameError, name=name, known=known,
            )
        if len(args) != arity:
            raise self._error(
                f"'{name}' takes {arity} argument{'s' if arity > 1 else ''}, got {len(args)}", span
            )
        if step is not None:
            if name in ("prev", "next") and isinstance(args[0], S.Expr):  # prev(x): a value
                return S.ValueStep(name, args[0], span=span)
            return step(self.formula(args[0], f"as the argument of '{name}'"), span=span)
        role = f"as an argument of '{name}'"
        exprs = [self.expr(a, role) for a in args]
        if arity == 1:
            return S.Func(name, exprs[0], span=span)
        return S.Func2(name, exprs[0], exprs[1], span=span)

    def _unary(self, cls, meta, children):
        interval, arg = children
        arg = self.formula(arg, f"as the operand of '{cls.keyword}'")
        return cls(arg, interval or S.Interval(), span=_span(meta))

    def always(self, meta, children):
        return self._unary(S.Always, meta, children)

    def eventually(self, meta, children):
        return self._unary(S.Eventually, meta, children)

    def historically(self, meta, children):
        return self._unary(S.Historically, meta, children)

    def once(self, meta, children):
        return self._unary(S.Once, meta, children)

    def _binary(self, cls, meta, children):
        left, interval, right = children
        role = f"as an operand of '{cls.keyword}'"
        left, right = self.formula(left, role), self.formula(right, role)
        return cls(left, right, interval or S.Interval(), span=_span(meta))

    def until(self, meta, children):
        return self._binary(S.Until, meta, children)

    def since(self, meta, children):
        return self._binary(S.Since, meta, children)

    # -- intervals -----------------------------------------------------------------------------

    def interval(self, meta, children):
        lo, hi = (self.constant(self.expr(c, "as an interval bound"), "an interval bound") for c in children)
        span = _span(meta)
        text = f"[{_num(lo)}, {_num(hi)}]"
        if math.isinf(lo) and lo > 0:
            raise self._error(f"the lower bound of interval {text} must be finite, not inf", span)
        if lo < 0 or hi < 0:
            raise self._error(f"interval {text} has a negative bound; bounds must be >= 0", span)
        if lo > hi:
            raise self._error(
                f"interval {text} is empty: its lower bound is greater than its upper bound", span
            )
        return S.Interval(lo, hi)

    def constant(self, node: S.Expr, what: str) -> float:
        """Value of an expression made of numbers and parameters only (folded, no recursion)."""

        def value(n: S.Node, kids: tuple[float, ...]) -> float:
            if isinstance(n, S.Const):
                return n.value
            if isinstance(n, S.Neg):
                return -kids[0]
            if isinstance(n, S.Abs):
                return abs(kids[0])
            if isinstance(n, (S.Func, S.Func2)):
                try:
                    return apply_scalar(n.name, *kids)
                except STLError as exc:
                    raise self._error(f"{what}: {exc.message}", n.span) from None
            if isinstance(n, S.BinOp):
                left, right = kids
                if n.op == "/" and right == 0:
                    raise self._error(f"division by zero in {what}", n.span)
                out = {"+": left + right, "-": left - right, "*": left * right}.get(n.op)
                out = left / right if out is None else out
                if math.isnan(out):
                    raise self._error(f"{what} is not a number (nan)", n.span)
                return out
            assert isinstance(n, S.Var)
            known = tuple(sorted(k for k, v in self.env.items() if isinstance(v, S.Const)))
            raise self._error(
                f"{what} must be made of numbers and parameters, but '{n.name}' is not a parameter"
                + did_you_mean(n.name, known),
                n.span,
                UnknownNameError,
                name=n.name,
                known=known,
            )

        return node.fold(value)


# ---------------------------------------------------------------------------------------------
# Lark errors -> STLSyntaxError
# ---------------------------------------------------------------------------------------------


def _display(name: str) -> str:
    """How a terminal reads in a message: ``RPAR`` -> ``')'``, ``NAME`` -> ``a name``."""
    if name in _REGEX_NAMES:
        return _REGEX_NAMES[name]
    try:
        pattern = _lark().get_terminal(name).pattern
    except KeyError:
        return name
    return f"'{pattern.value}'" if isinstance(pattern, PatternStr) else name


def _value_of(name: str) -> str | None:
    try:
        pattern = _lark().get_terminal(name).pattern
    except KeyError:
        return None
    return pattern.value if isinstance(pattern, PatternStr) else None


def _expected_phrase(expected: set[str]) -> tuple[str, tuple[str, ...]]:
    """A readable summary of the terminals the parser would have accepted."""
    values = {name: _value_of(name) for name in expected}
    parts: list[str] = []
    rest = set(expected)
    if "NUMBER" in expected:  # an operand position
        is_formula = any(v in _PREFIX for v in values.values())
        parts.append("a formula" if is_formula else "an expression")
        rest -= _OPERAND_START | {n for n, v in values.items() if v in _PREFIX}
    operators = {n for n in rest if values[n] in _INFIX or n in _INFIX_TERMINALS}
    rest -= operators
    if operators:
        # After a complete operand '(' could only open a call ("x(" if x were a function):
        # listing it would only confuse.
        rest.discard("LPAR")
    listed = [_display(n) for n in sorted(rest, key=lambda n: (n == "$END", n == "NAME", _display(n)))]
    parts += listed
    if operators:
        parts.append("an operator")
    if not parts:
        phrase = "something else"
    elif len(parts) == 1:
        phrase = parts[0]
    else:
        phrase = ", ".join(parts[:-1]) + " or " + parts[-1]
    return phrase, tuple(sorted(_display(n) for n in expected))


def _acceptable(err: UnexpectedToken) -> set[str]:
    """Terminals the parser would really accept at the error.

    ``err.expected`` comes from a LALR state that may be shared with other contexts (a spec
    statement, an interval), so it can list tokens that would fail a step later; the interactive
    parser tries each one.
    """
    try:
        accepted = set(err.interactive_parser.accepts())
    except Exception:  # pragma: no cover - fall back to the state's own list
        accepted = set()
    # Nothing at all: Lark already reduced to the complete input (a valid formula or spec), so
    # only the end, or an operator continuing the last operand, would have fit.
    return accepted or set(err.expected) or {"$END", "CMP_OP"}


def _found(tok: Token) -> str:
    if tok.type == "$END":
        return "end of input"
    if tok.type == "NAME":
        return f"name '{tok}'"
    if tok.type == "NUMBER":
        return f"number '{tok}'"
    if str(tok) in KEYWORDS:
        return f"keyword '{tok}'"
    return f"'{tok}'"


def _syntax_error(err: UnexpectedInput, text: str, source: str) -> STLSyntaxError:
    if isinstance(err, UnexpectedToken):
        tok = err.token
        expected = _acceptable(err)
        phrase, names = _expected_phrase(expected)
        message = f"unexpected {_found(tok)}; expected {phrase}"
        if str(tok) in KEYWORDS and "NAME" in expected:
            message += f" ('{tok}' is a reserved keyword and cannot be used as a name)"
        elif tok.type == "EQUAL":
            message += " (did you mean '=='?)"
        if tok.type == "$END":
            # Lark places end-of-input on the last token; point just after it instead.
            if getattr(tok, "end_line", None) is not None and text.strip():
                line, column = tok.end_line, tok.end_column
            else:
                line, column = 1, 1
        else:
            line, column = tok.line, tok.column
        return STLSyntaxError(
            message, expected=names, source=source, line=line, column=column, text=text
        )
    if isinstance(err, UnexpectedCharacters):
        return STLSyntaxError(
            f"unexpected character {err.char!r}",
            source=source,
            line=err.line,
            column=err.column,
            text=text,
        )
    line = err.line if isinstance(err.line, int) and err.line > 0 else None
    column = err.column if isinstance(err.column, int) and err.column > 0 else None
    return STLSyntaxError("unexpected end of input", source=source, line=line, column=column, text=text)
