"""Exit statuses of the command lines, and the guard that keeps a crash from looking like a verdict.

Every command line of the project (``stl``, ``advtrain``, ``adveval``, ``advsweep``) exits with

=====  ===================================================================================
0      success: every requirement satisfied (or the command did its job)
1      a requirement is violated (``advtrain``: the training diverged)
2      bad input or usage: one line ``prog: error: what is wrong, and where``
3      an unexpected internal error: one line naming the input and the error; the traceback
       only with ``--debug`` or the environment variable ``STL_ADVERSARIAL_DEBUG=1``
130    interrupted (Ctrl-C)
141    the reader of the output went away (``stl check ... | head``): no message, as any
       command in a pipe
=====  ===================================================================================

:func:`guarded` runs a command's body and turns whatever escapes it into statuses 3 and 130, so
that a bug can never exit 1 ("violated"). Bad input (status 2) is the command's own business: it
knows how to word it. Private to the project; ``adversarial``'s command lines import it.

Example:
    >>> import contextlib, io
    >>> with contextlib.redirect_stderr(io.StringIO()) as err:
    ...     status = guarded("demo", lambda: 1 // 0, inputs=["spec.stl"])
    >>> status
    3
    >>> print(err.getvalue().strip())  # doctest: +NORMALIZE_WHITESPACE
    demo: internal error on spec.stl: ZeroDivisionError: integer division or modulo by zero
    (a bug: --debug or STL_ADVERSARIAL_DEBUG=1 shows the traceback)
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import traceback
from collections.abc import Callable, Sequence

__all__ = [
    "DEBUG_ENV",
    "EXIT_BAD_INPUT",
    "EXIT_BROKEN_PIPE",
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_VIOLATED",
    "add_time_base",
    "debug_requested",
    "guarded",
]

EXIT_OK = 0
EXIT_VIOLATED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a command killed by it

DEBUG_ENV = "STL_ADVERSARIAL_DEBUG"
"""Set to anything but ``""`` or ``"0"`` to get tracebacks of internal errors (as ``--debug``)."""


def debug_requested(flag: bool = False) -> bool:
    """True if ``flag`` (a ``--debug`` option) or the environment asks for tracebacks."""
    return bool(flag) or os.environ.get(DEBUG_ENV, "").strip() not in ("", "0")


def _shorten(text: str, limit: int = 60) -> str:
    text = " ".join(str(text).split())  # one line, whatever the input holds
    text = text.encode("unicode_escape").decode("ascii") if not text.isprintable() else text
    return text if len(text) <= limit else text[: limit - 3] + "..."


def guarded(
    prog: str,
    run: Callable[[], int],
    *,
    inputs: Sequence[str] = (),
    debug: bool = False,
) -> int:
    """``run()``'s exit status; an exception that escapes it becomes status 3 (or 130).

    Args:
        prog: the program's name, first word of every message.
        run: the command's body; returns its exit status.
        inputs: what the command was working on (files, an inline formula), named in the
            message so that the user knows what to report.
        debug: print the traceback too (also when :data:`DEBUG_ENV` is set).

    Returns:
        ``run()``'s status, :data:`EXIT_INTERNAL` for an unexpected exception,
        :data:`EXIT_INTERRUPTED` for Ctrl-C, :data:`EXIT_BROKEN_PIPE` when stdout's reader
        went away. ``SystemExit`` passes through.
    """
    try:
        return int(run())
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # Point stdout at /dev/null so that the interpreter's final flush does not fail again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):  # no real stdout (tests): nothing to silence
            pass
        finally:
            os.close(devnull)
        return EXIT_BROKEN_PIPE
    except Exception as exc:  # noqa: BLE001 - the point: nothing escapes as a traceback
        where = ", ".join(_shorten(i, 200) for i in inputs if i)
        message = _shorten(str(exc), 200)
        line = f"{prog}: internal error{f' on {where}' if where else ''}: {type(exc).__name__}"
        line += f": {message}" if message else ""
        if debug_requested(debug):
            print(line, file=sys.stderr)
            traceback.print_exc(file=sys.stderr)
        else:
            print(f"{line} (a bug: --debug or {DEBUG_ENV}=1 shows the traceback)", file=sys.stderr)
        return EXIT_INTERNAL


def ascii_float(text: str) -> float:
    """``float(text)`` for plain ASCII numbers only (Python also reads '１' and '1_0').

    Raises:
        ValueError: ``text`` is not a plain ASCII number.
    """
    if not text.isascii() or "_" in text:
        raise ValueError(text)
    return float(text)


def positive_float(text: str) -> float:
    """An argparse ``type``: a finite ASCII number ``> 0`` (``--dt``, ``--idle``).

    Example:
        >>> positive_float("0.05")
        0.05
    """
    try:
        value = ascii_float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def add_time_base(parser: argparse.ArgumentParser, what: str) -> None:
    """``--dt`` and ``--time-column``: how ``stl check`` and ``stl monitor`` find the time base.

    Args:
        parser: the command's parser.
        what: what is read, for the help (``"trace"``, ``"stream"``).
    """
    parser.add_argument("--dt", type=positive_float, metavar="DT",
                        help=f"sampling period, for a {what} without a time column")
    parser.add_argument("--time-column", default="time", metavar="NAME",
                        help="name of the timestamp column (default: time)")
