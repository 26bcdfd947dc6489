"""The ``stl`` command line: check traces against formulas and spec files.

::

    stl check FORMULA_OR_SPEC TRACE [-p NAME=VALUE]... [--dt DT] [--time-column NAME]
              [--format csv|parquet|feather] [--json] [--output ROBUSTNESS.csv] [--plot PLOT.png [--unit NAME=UNIT]...]
    stl monitor FORMULA_OR_SPEC [TRACE|-] [--follow] [--json] [--keep-going] ...
                                                      a live stream, verdicts once decided
    stl print FORMULA_OR_SPEC [-p NAME=VALUE]...      canonical form of each requirement
    stl signals FORMULA_OR_SPEC [-p NAME=VALUE]...    the signals a trace must provide

``FORMULA_OR_SPEC`` is a spec file (one that exists) or else a formula written inline, which
becomes one requirement named ``phi``. ``TRACE`` is a CSV file with a header row, or ``-`` for
standard input, or a Parquet or Feather file (by extension or ``--format``; these need the
``[arrow]`` extra, pyarrow, which also speeds up reading large CSVs).

A requirement is satisfied when its robustness at the first sample is ``>= 0``; the table also
gives the first time at which the robustness signal is negative (the first sample from which
the requirement, checked from there on, fails).

Exit status: 0 every requirement satisfied, 1 some requirement violated, 2 bad usage or bad
input (the message says ``file:line:col: what``, with the offending line and a caret for
formulas and specs), 3 an internal error (one line; ``--debug`` shows the traceback), 130
interrupted (see :mod:`stl._main`).

This module never imports torch, and matplotlib only for ``--plot``.

Example:
    >>> import io, contextlib, tempfile, os
    >>> path = os.path.join(tempfile.mkdtemp(), "t.csv")
    >>> _ = open(path, "w").write("time,x\\n0,1\\n1,2\\n2,5\\n")
    >>> with contextlib.redirect_stdout(io.StringIO()) as out:
    ...     status = main(["check", "G(x <= 3)", path])
    >>> status, "violated" in out.getvalue()
    (1, True)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import stat
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stl import _cli_monitor
from stl._main import DEBUG_ENV, EXIT_BAD_INPUT, add_time_base, ascii_float, guarded
from stl._names import KEYWORDS, check_signals, did_you_mean
from stl._output import atomic_write, check_output, json_number
from stl._output import short as _num
from stl.backends import INTERPOLATIONS
from stl.errors import SpecError, STLError, UnknownNameError, printable

if TYPE_CHECKING:  # pragma: no cover
    from stl.syntax import Formula
    from stl.traces import Trace

__all__ = ["main"]

_PROG = "stl"
_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")  # a word of a formula: a name or a keyword
_SPEC_PATH_RE = re.compile(r"[\w./\\~:-]+\.stl")


class _UsageError(Exception):
    """Bad command-line usage found after argparse (a malformed ``-p``)."""


@dataclass(frozen=True)
class _Requirement:
    name: str
    formula: Formula
    weight: float


@dataclass(frozen=True)
class _Loaded:
    """The requirements to check, with the text they were parsed from (for carets)."""

    requirements: tuple[_Requirement, ...]
    text: str
    source: str
    inline: bool


@dataclass(frozen=True)
class _Result:
    requirement: _Requirement
    robustness: np.ndarray  # [T]

    @property
    def initial(self) -> float:
        return float(self.robustness[0])

    @property
    def satisfied(self) -> bool:
        return bool(self.robustness[0] >= 0)  # NaN counts as violated

    def first_violation(self, time: np.ndarray) -> float | None:
        neg = np.flatnonzero(self.robustness < 0)
        return float(time[neg[0]]) if neg.size else None


# ---------------------------------------------------------------------------------------------
# Entry point
# ---------------------------------------------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``stl`` command line.

    Args:
        argv: the arguments after the program name (``sys.argv[1:]`` when ``None``).

    Returns:
        the exit status: 0 all requirements satisfied (or a command other than ``check``
        succeeded), 1 some requirement violated, 2 bad usage or bad input, 3 an internal
        error, 130 interrupted.

    Example:
        >>> main(["print", "G[0,5](x<=1&y>0)"])
        G[0, 5](x <= 1 & y > 0)
        0
    """
    parser = _build_parser()
    try:
        args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    except SystemExit as exc:  # argparse has printed usage or help already
        return int(exc.code) if isinstance(exc.code, int) else EXIT_BAD_INPUT
    inputs = [getattr(args, "spec", ""), getattr(args, "trace", "")]
    return guarded(_PROG, lambda: _run(parser, args), inputs=inputs, debug=args.debug)


def _run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """The command, with bad input turned into its one-line message and status 2."""
    try:
        return int(args.func(args))
    except STLError as err:
        _print_error(err)
        return EXIT_BAD_INPUT
    except _UsageError as err:
        parser.print_usage(sys.stderr)
        print(f"{_PROG}: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        raise  # guarded() ends quietly, as any command in a pipe
    except OSError as err:  # the file system refused (disk full, permission): not a bug
        where = f"{err.filename}: " if getattr(err, "filename", None) else ""
        print(f"{_PROG}: error: {where}{err.strerror or err}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=_PROG,
        description="Signal Temporal Logic: check recorded traces against formulas and specs.",
    )
    debug = argparse.ArgumentParser(add_help=False)
    debug.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help=f"show the traceback of an internal error (or set {DEBUG_ENV}=1)")
    parser.add_argument("--debug", action="store_true", default=False, help=argparse.SUPPRESS)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    def add_params(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "-p", "--param", action="append", default=[], metavar="NAME=VALUE",
            help="set a parameter (repeatable); overrides a spec's default",
        )

    def add_spec(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "spec", metavar="FORMULA_OR_SPEC",
            help="a spec file (.stl) or a formula, e.g. 'G[0,10](d >= 2)'",
        )

    check = sub.add_parser(
        "check", parents=[debug], help="check a trace against a formula or spec",
        description="Check a trace against each requirement of a spec (or one formula). "
        "Exit status 0: all satisfied, 1: some violated, 2: bad input, 3: internal error.",
    )
    add_spec(check)
    check.add_argument("trace", metavar="TRACE",
                       help="CSV file with a header row (or - for stdin), Parquet or Feather file")
    def add_interpolation(p: argparse.ArgumentParser) -> None:
        p.add_argument("--interpolation", choices=INTERPOLATIONS, default="samples",
                       help="read signals between samples not at all (samples, the default), "
                       "held until the next sample (previous) or interpolated linearly (linear; "
                       "not for stl monitor): dense time, docs/semantics.md")

    add_interpolation(check)
    check.add_argument("--format", choices=("csv", "parquet", "feather"), default=None,
                       help="trace format (default: from the extension: .parquet/.pq, "
                       ".feather/.arrow/.ipc, anything else CSV); Parquet and Feather need "
                       "the [arrow] extra (pyarrow)")
    add_params(check)
    add_time_base(check, "trace")
    check.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    check.add_argument("--output", metavar="ROBUSTNESS.csv",
                       help="write the robustness signals (time and one column per requirement)")
    check.add_argument("--plot", metavar="PLOT.png",
                       help="plot the signals used and each robustness signal")
    check.add_argument("--unit", action="append", default=[], metavar="NAME=UNIT",
                       help="unit of a signal (or of time) for the plot's labels, e.g. d=m")
    check.set_defaults(func=_cmd_check)

    monitor = sub.add_parser(
        "monitor", parents=[debug], help="monitor a live stream of CSV rows, verdicts as soon as decided",
        description="Check a stream of CSV rows (a pipe, stdin, or --follow on a growing file) "
        "against each requirement, printing each verdict once it is decided. "
        "Exit status 0: all satisfied, 1: some violated, 2: bad input.",
    )
    add_spec(monitor)
    _cli_monitor.add_arguments(monitor)
    add_interpolation(monitor)
    add_params(monitor)
    monitor.set_defaults(func=_cmd_monitor)

    show = sub.add_parser("print", parents=[debug], help="print the canonical form of a formula or spec")
    add_spec(show)
    add_params(show)
    show.set_defaults(func=_cmd_print)

    signals = sub.add_parser("signals", parents=[debug], help="list the signals a formula or spec uses")
    add_spec(signals)
    add_params(signals)
    signals.set_defaults(func=_cmd_signals)
    return parser


# ---------------------------------------------------------------------------------------------
# Commands
# ---------------------------------------------------------------------------------------------


def _cmd_check(args: argparse.Namespace) -> int:
    from stl.traces import read_trace

    loaded = _load(args.spec, _parse_params(args.param))
    units = _parse_units(args.unit)
    # Output problems are found before any work: never a long check lost to a typo.
    inputs = [p for p in ([] if loaded.inline else [loaded.source]) + [args.trace] if p != "-"]
    _check_outputs(args, units, inputs)
    trace = read_trace(args.trace, format=args.format, time_column=args.time_column, dt=args.dt)
    for req in loaded.requirements:
        _check_signals(req.formula, trace.names, loaded)
    _warn_short_trace(loaded, trace)
    results = [
        _Result(req, np.asarray(
            req.formula.robustness(trace.signals, trace.time, interpolation=args.interpolation),
            dtype=np.float64,
        ))
        for req in loaded.requirements
    ]
    if args.output:
        _write_robustness(args.output, trace, results, inputs)
    if args.plot:
        from stl import _plot  # matplotlib is slow to import: only when asked

        _plot.plot_check(
            args.plot, trace,
            [(r.requirement.name, r.requirement.formula, r.robustness) for r in results],
            units=units,
            time_label=args.time_column if args.dt is None else "time",
            inputs=inputs,
        )
    satisfied = all(r.satisfied for r in results)
    if args.json:
        print(json.dumps(_json_report(trace, results), indent=2))
    else:
        print(_table(loaded, trace, results, color=_use_color(sys.stdout)))
    return 0 if satisfied else 1


def _check_outputs(args: argparse.Namespace, units: dict[str, str], inputs: list[str]) -> None:
    """Refuse bad ``--output`` / ``--plot`` paths, plot formats and unit labels up front."""
    targets = []
    for what, path in (("--output", args.output), ("--plot", args.plot)):
        if path:
            targets.append(check_output(path, inputs=inputs, what=what))
    if len(targets) == 2 and os.path.abspath(targets[0]) == os.path.abspath(targets[1]):
        raise _UsageError("--output and --plot name the same file")
    if args.plot:
        from stl import _plot

        _plot.check_options(args.plot, units)


def _cmd_monitor(args: argparse.Namespace) -> int:
    loaded = _load(args.spec, _parse_params(args.param))
    return _cli_monitor.run(
        args,
        [(req.name, req.formula) for req in loaded.requirements],
        lambda formula, names: _check_signals(formula, names, loaded),
    )


def _cmd_print(args: argparse.Namespace) -> int:
    loaded = _load(args.spec, _parse_params(args.param))
    if loaded.inline:
        print(loaded.requirements[0].formula)
    else:
        for req in loaded.requirements:
            print(f"{req.name}: {req.formula}")
    return 0


def _cmd_signals(args: argparse.Namespace) -> int:
    loaded = _load(args.spec, _parse_params(args.param))
    for name in sorted({s for r in loaded.requirements for s in r.formula.signals}):
        print(name)
    return 0


# ---------------------------------------------------------------------------------------------
# Loading formulas and specs
# ---------------------------------------------------------------------------------------------


def _parse_params(items: Sequence[str]) -> dict[str, float]:
    params: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not _NAME_RE.fullmatch(name):
            raise _UsageError(f"-p expects NAME=VALUE (e.g. -p dmax=10), got {item!r}")
        if name in KEYWORDS:
            raise _UsageError(f"-p {name}: {name!r} is a reserved keyword of the STL language, not a parameter")
        try:
            params[name] = ascii_float(value)
        except ValueError:
            raise _UsageError(f"-p {name}: expected a number, got {value!r}") from None
        if math.isnan(params[name]):
            raise _UsageError(f"-p {name}: expected a number, got {value!r}")
    return params


def _parse_units(items: Sequence[str]) -> dict[str, str]:
    units: dict[str, str] = {}
    for item in items:
        name, sep, unit = item.partition("=")
        if not sep or not name.strip() or not unit.strip():
            raise _UsageError(f"--unit expects NAME=UNIT (e.g. --unit d=m), got {item!r}")
        units[name.strip()] = unit.strip()
    return units


def _load(arg: str, params: dict[str, float]) -> _Loaded:
    """A spec file if ``arg`` names an existing file, else an inline formula."""
    kind = _file_kind(arg)
    if kind == "file":
        return _load_spec(Path(arg), params)
    if kind == "dir":
        raise SpecError("is a directory, not a spec file or a formula", source=arg)
    if _SPEC_PATH_RE.fullmatch(arg):  # no formula looks like 'name.stl'
        raise SpecError("no such spec file", source=arg)
    return _load_formula(arg, params)


def _file_kind(arg: str) -> str | None:
    """``"file"``, ``"dir"`` or ``None`` (nothing there, or text that cannot be a path at all:
    a formula longer than a file name may be, one with a NUL character...)."""
    try:
        st = os.stat(arg)
    except (OSError, ValueError):
        return None
    return "dir" if stat.S_ISDIR(st.st_mode) else "file"


def _load_spec(path: Path, params: dict[str, float]) -> _Loaded:
    from stl.spec import load_spec

    # load_spec itself rejects a -p that the spec does not declare.
    spec = load_spec(path, params or None)
    reqs = tuple(_Requirement(r.name, r.formula, float(r.weight)) for r in spec.requirements)
    text = getattr(spec, "text", None) or path.read_text(encoding="utf-8", errors="replace")
    return _Loaded(reqs, text, str(getattr(spec, "source", None) or path), inline=False)


def _load_formula(text: str, params: dict[str, float]) -> _Loaded:
    from stl.parser import parse

    source = "<formula>"
    # A parameter is unknown when the formula never mentions its name (keywords cannot be names).
    used = set(_NAME_RE.findall(text))
    for name in params:
        if name not in used:
            names = tuple(sorted(used))
            raise UnknownNameError(
                f"unknown parameter {name!r} given with -p: the formula does not use it"
                f"{did_you_mean(name, names)}",
                source=source, name=name, known=names,
            )
    formula = parse(text, params=params or None)
    return _Loaded((_Requirement("phi", formula, 1.0),), text, source, inline=True)


def _check_signals(formula: Formula, available: Sequence[str], loaded: _Loaded) -> None:
    """Raise UnknownNameError, with a caret at its use, for a signal the trace lacks."""
    try:
        check_signals(formula, available, text=loaded.text, source=loaded.source)
    except UnknownNameError as err:
        if loaded.inline and err.name:
            err.message += f" (if {err.name!r} is a parameter, give it with -p {err.name}=VALUE)"
        raise


def _warn_short_trace(loaded: _Loaded, trace: Trace) -> None:
    duration = trace.duration
    for req in loaded.requirements:
        horizon = req.formula.horizon
        # The same relative tolerance as the window bounds: i*dt round-off is not "short".
        if math.isfinite(horizon) and horizon > duration + 1e-9 * max(1.0, abs(horizon)):
            print(
                f"{_PROG}: warning: requirement {req.name!r} looks {_num(horizon)} time units "
                f"ahead but the trace lasts {_num(duration)}: its windows are cut at the end "
                "of the trace",
                file=sys.stderr,
            )


# ---------------------------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------------------------


def _json_report(trace: Trace, results: Sequence[_Result]) -> dict[str, Any]:
    return {
        "satisfied": all(r.satisfied for r in results),
        "requirements": [
            {
                "name": r.requirement.name,
                "formula": str(r.requirement.formula),
                "robustness": json_number(r.initial),
                "satisfied": r.satisfied,
                "weight": r.requirement.weight,
                "first_violation": json_number(r.first_violation(trace.time)),
            }
            for r in results
        ],
    }


def _use_color(stream: Any) -> bool:
    if os.environ.get("NO_COLOR"):
        return False
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty())


def _paint(text: str, ok: bool, color: bool) -> str:
    if not color:
        return text
    return f"\x1b[{'32' if ok else '31'}m{text}\x1b[0m"


def _table(loaded: _Loaded, trace: Trace, results: Sequence[_Result], *, color: bool) -> str:
    head = ("requirement", "robustness", "verdict", "first violation", "formula")
    rows = []
    for r in results:
        fv = r.first_violation(trace.time)
        rows.append((
            r.requirement.name,
            _num(r.initial),
            "satisfied" if r.satisfied else "violated",
            "-" if fv is None else f"t = {_num(fv)}",
            str(r.requirement.formula),
        ))
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head)]

    def fmt(row: Sequence[str], ok: bool | None = None) -> str:
        cells = [
            row[0].ljust(widths[0]),
            row[1].rjust(widths[1]),
            row[2].ljust(widths[2]) if ok is None else _paint(row[2].ljust(widths[2]), ok, color),
            row[3].ljust(widths[3]),
            row[4],
        ]
        return "  ".join(cells).rstrip()

    nsat = sum(r.satisfied for r in results)
    span = f"t = {_num(float(trace.time[0]))} .. {_num(float(trace.time[-1]))}"
    lines = [
        f"{printable(trace.source)}: {len(trace)} samples, {span}",
        "",
        fmt(head),
        "  ".join("-" * w for w in widths),
        *(fmt(row, r.satisfied) for row, r in zip(rows, results)),
        "",
    ]
    if nsat == len(results):
        lines.append(_paint(f"SATISFIED: all {len(results)} requirement(s) hold", True, color))
    else:
        bad = ", ".join(r.requirement.name for r in results if not r.satisfied)
        lines.append(_paint(
            f"VIOLATED: {len(results) - nsat} of {len(results)} requirement(s) fail ({bad})",
            False, color,
        ))
    return "\n".join(lines)


def _write_robustness(
    path: str, trace: Trace, results: Sequence[_Result], inputs: Sequence[str]
) -> None:
    """Write ``time`` and one robustness column per requirement, atomically."""
    names = [r.requirement.name for r in results]
    table = np.column_stack([trace.time, *(r.robustness for r in results)])

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="\n") as f:
            f.write(",".join(["time", *names]) + "\n")
            np.savetxt(f, table, delimiter=",", fmt="%.12g")

    atomic_write(path, write, inputs=inputs, what="--output")


def _print_error(err: STLError) -> None:
    print(f"{_PROG}: error: {err}", file=sys.stderr)
    context = err.context()
    if context:
        print(context, file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
