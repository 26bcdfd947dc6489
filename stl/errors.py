"""The one error hierarchy of the ``stl`` package.

::

    STLError                    every error this package raises on bad input
    ├── STLSyntaxError          a formula or spec that does not parse
    ├── UnknownNameError        a signal, parameter or definition that is not known
    ├── SpecError               a spec that parses but is not valid (no requirement, duplicates...)
    └── TraceError              a trace that cannot be used (missing column, NaN, ragged CSV...)

Every error carries, where it is known, the ``source`` name (a file name or ``"<formula>"``),
``line`` and ``column`` (1-based) and the ``text`` it refers to, so that
``str(err)`` is a single line and :meth:`STLError.context` shows the line with a caret.
"""

from __future__ import annotations

__all__ = ["STLError", "STLSyntaxError", "SpecError", "TraceError", "UnknownNameError"]


class STLError(Exception):
    """Root of every error raised on bad input.

    Args:
        message: what is wrong, in one line.
        source: where the input came from (file name, ``"<formula>"``, ``"<stdin>"``).
        line: 1-based line of the offending token (or CSV row), if known.
        column: 1-based column of the offending token (or CSV column), if known.
        text: the whole input text, used by :meth:`context`.

    Example:
        >>> err = STLError("unexpected ')'", source="<formula>", line=1, column=5, text="G(x >)")
        >>> str(err)
        "<formula>:1:5: unexpected ')'"
        >>> print(err.context())
        G(x >)
            ^
    """

    def __init__(
        self,
        message: str,
        *,
        source: str | None = None,
        line: int | None = None,
        column: int | None = None,
        text: str | None = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.source = source
        self.line = line
        self.column = column
        self.text = text

    @property
    def location(self) -> str:
        """``source:line:column`` with the parts that are known (may be empty)."""
        parts = [p for p in (self.source, self.line, self.column) if p is not None]
        return ":".join(str(p) for p in parts)

    def __str__(self) -> str:
        loc = self.location
        return printable(f"{loc}: {self.message}" if loc else self.message)

    def context(self) -> str:
        """The offending line followed by a caret under the offending column ('' if unknown)."""
        if self.text is None or self.line is None:
            return ""
        lines = self.text.splitlines() or [""]
        if not 1 <= self.line <= len(lines):
            return ""
        src = lines[self.line - 1]
        col = max(1, self.column or 1)
        # Keep tabs so the caret lines up under the same glyph.
        pad = "".join(ch if ch == "\t" else " " for ch in src[: col - 1])
        return f"{src}\n{pad}^"


def printable(text: str) -> str:
    r"""``text`` with every non-printable character escaped (``ESC`` becomes ``\x1b``).

    Messages echo names from files (a CSV header, a file name); a control character in one must
    not reach the terminal as such.

    Example:
        >>> print(printable("col\x1b[2J"), printable("ρ ≥ 0"))
        col\x1b[2J ρ ≥ 0
    """
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class STLSyntaxError(STLError):
    """A formula or spec that does not parse; ``expected`` lists what would have been accepted."""

    def __init__(self, message: str, *, expected: tuple[str, ...] = (), **kwargs) -> None:
        super().__init__(message, **kwargs)
        self.expected = expected


class UnknownNameError(STLError):
    """A name (signal, parameter, definition) that is not known; ``known`` lists the known ones."""

    def __init__(self, message: str, *, name: str = "", known: tuple[str, ...] = (), **kwargs) -> None:
        super().__init__(message, **kwargs)
        self.name = name
        self.known = known


class SpecError(STLError):
    """A spec that parses but is not valid: no requirement, a duplicate name, a bad weight..."""


class TraceError(STLError):
    """A trace that cannot be monitored: missing or ragged columns, non-numeric values, NaN, bad time."""
