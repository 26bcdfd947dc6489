"""Names: what may be a name, and the one "unknown name" message with its did-you-mean.

Every check of a user-given name in ``stl`` (signals, parameters, requirements, semantics,
``-p`` on the command line) goes through this module, so the messages read alike::

    unknown signal 'spd' (did you mean 'speed'?); available signals: dist, speed

Private to ``stl``; ``adversarial`` may import :func:`did_you_mean` (it sits above stl).

Example:
    >>> did_you_mean("sped", ["speed", "dist"])
    " (did you mean 'speed'?)"
    >>> check_name("G", "parameter")
    Traceback (most recent call last):
      ...
    stl.errors.STLError: parameter name 'G' is a reserved keyword of the STL language
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable, Sequence
from typing import NoReturn

from stl import syntax as S
from stl.errors import STLError, UnknownNameError, printable

__all__ = [
    "KEYWORDS",
    "check_name",
    "check_signals",
    "did_you_mean",
    "is_name",
    "listing",
    "unknown_name",
    "unknown_signal_error",
]

#: Reserved words: none of them can be a signal, parameter, definition or requirement name.
KEYWORDS: frozenset[str] = frozenset(
    "G F U H O S always eventually until historically once since not and or xor implies iff "
    "true false inf abs param require weight".split()
)

_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def is_name(text: str) -> bool:
    """True if ``text`` can be a name in a formula: an ASCII identifier that is no keyword.

    Example:
        >>> is_name("dmax"), is_name("G"), is_name("1x"), is_name("déjà")
        (True, False, False, False)
    """
    return bool(_NAME_RE.fullmatch(text)) and text not in KEYWORDS


def check_name(name: str, what: str) -> str:
    """``name`` if it can be a name (see :func:`is_name`), else an STLError saying why.

    Args:
        name: the candidate.
        what: what it names, for the message (``"parameter"``).
    """
    if name in KEYWORDS:
        raise STLError(f"{what} name {name!r} is a reserved keyword of the STL language")
    if not _NAME_RE.fullmatch(name):
        raise STLError(
            f"{what} name {name!r} is not a name: use letters, digits and '_' (not first a digit)"
        )
    return name


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for up to three known names close to ``name``, else ``''``.

    Example:
        >>> did_you_mean("spped", ["speed", "sped", "v"])
        " (did you mean 'sped' or 'speed'?)"
        >>> did_you_mean("zzz", ["dmax"])
        ''
    """
    close = difflib.get_close_matches(str(name), [str(k) for k in known], n=3, cutoff=0.6)
    if not close:
        return ""
    return " (did you mean " + " or ".join(f"{c!r}" for c in close) + "?)"


def listing(names: Sequence[str], limit: int = 20) -> str:
    """``a, b, c`` (at most ``limit`` names, then ``...``), or ``none``.

    Example:
        >>> listing(["a", "b"]), listing([]), listing(list("abcd"), limit=2)
        ('a, b', 'none', 'a, b, ...')
    """
    if not names:
        return "none"
    return ", ".join(printable(n) for n in names[:limit]) + (", ..." if len(names) > limit else "")


def unknown_name(
    kind: str, name: str, known: Iterable[str], *, available: str | None = None, **where
) -> UnknownNameError:
    """The UnknownNameError for an unknown ``kind`` (``"signal"``, ``"requirement"``...).

    ``available`` names the listing (default ``"available {kind}s"``); ``where`` is passed on
    (``source``, ``line``, ``column``, ``text``).

    Example:
        >>> str(unknown_name("requirement", "saf", ["safe", "fast"]))
        "unknown requirement 'saf' (did you mean 'safe'?); available requirements: fast, safe"
    """
    names = tuple(sorted({str(k) for k in known}))
    label = available or f"available {kind}s"
    return UnknownNameError(
        f"unknown {kind} {name!r}{did_you_mean(name, names)}; {label}: {listing(names)}",
        name=name,
        known=names,
        **where,
    )


def unknown_signal_error(
    name: str,
    known: Iterable[str],
    span: S.Span | None = None,
    text: str | None = None,
    source: str | None = None,
) -> NoReturn:
    """Raise the UnknownNameError for a signal that a trace or plugin does not provide.

    Args:
        name: the missing signal.
        known: the signals that are available (for the did-you-mean and the listing).
        span: where the signal is used (a :class:`~stl.syntax.Var`'s span), if known.
        text: the text the span refers to (for ``.context()``).
        source: the text's name.

    Raises:
        UnknownNameError: always.

    Example:
        >>> unknown_signal_error("spd", ["speed", "dist"])
        Traceback (most recent call last):
          ...
        stl.errors.UnknownNameError: unknown signal 'spd' (did you mean 'speed'?); available signals: dist, speed
    """
    raise unknown_name(
        "signal",
        name,
        known,
        source=source,
        line=span.line if span else None,
        column=span.column if span else None,
        text=text,
    )


def check_signals(
    formula: S.Formula, available: Iterable[str], *, text: str | None = None, source: str | None = None
) -> None:
    """Raise at the first use of a signal of ``formula`` that is not ``available``.

    Args:
        formula: a parsed formula (its spans locate the use in ``text``).
        available: the signal names a trace or a plugin provides.
        text: the text the formula was parsed from, for the caret context.
        source: its name (``"<formula>"``, a file name).

    Raises:
        UnknownNameError: naming the signal, with a did-you-mean over ``available``.

    Example:
        >>> from stl.parser import parse
        >>> check_signals(parse("x > 0 & y < 1"), ["x", "y"])  # all there: no error
        >>> check_signals(parse("x > 0 & y2 < 1"), ["x", "y"], text="x > 0 & y2 < 1")
        Traceback (most recent call last):
          ...
        stl.errors.UnknownNameError: 1:9: unknown signal 'y2' (did you mean 'y'?); available signals: x, y
    """
    check_all_signals([formula], available, text, source)


def check_all_signals(
    formulas: Iterable[S.Formula], available: Iterable[str], text: str | None, source: str | None
) -> None:
    """:func:`check_signals` over several formulas: the first missing use in the text wins."""
    known = {str(k) for k in available}
    missing = [n for f in formulas for n in f.walk() if isinstance(n, S.Var) and n.name not in known]
    if not missing:
        return
    # The first use in the text; uses without a span (built in code) come last, in tree order.
    order = {id(v): i for i, v in enumerate(missing)}
    first = min(
        missing,
        key=lambda v: (v.span is None, (v.span.line, v.span.column) if v.span else (0, 0), order[id(v)]),
    )
    unknown_signal_error(first.name, known, first.span, text, source)
