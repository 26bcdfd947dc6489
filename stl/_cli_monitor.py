"""``stl monitor``: check a live stream of CSV rows, printing each verdict once it is decided.

::

    stl monitor FORMULA_OR_SPEC [TRACE|-] [-p NAME=VALUE]... [--dt DT] [--time-column NAME]
                [--json] [--follow [--idle SECONDS]] [--keep-going]

Rows are read as they arrive (a pipe, standard input, or with ``--follow`` a file that is still
being written) and fed to one :class:`stl.online.Monitor` per requirement. A requirement's
verdict is its robustness at the first sample (as ``stl check``); it is printed the moment that
value is final, i.e. once the stream has passed the requirement's horizon, and so is the first
time from which the requirement fails, as soon as it is known. At the end of the stream the
remaining values are computed on windows cut at the last sample, as ``stl check`` does, and a
summary follows. With ``--json`` every event is one JSON object per line.

Exit status as ``stl check``: 0 every requirement satisfied, 1 some violated, 2 bad input (a
bad row: ``file:line:col: what``; with ``--keep-going`` a bad row is skipped with a warning).

The command is registered by :mod:`stl.cli`, which loads the spec and hands over the
requirements; this module reads the stream and reports.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import stat
import sys
import time as _time
from collections.abc import Callable, Iterator, Sequence
from typing import IO, Any

from stl._main import add_time_base, positive_float
from stl._output import json_number
from stl._output import short as _num
from stl.errors import TraceError
from stl.online import Monitor
from stl.syntax import Formula
from stl.traces import parse_csv_header, parse_csv_row

__all__ = ["add_arguments", "run"]

_PROG = "stl"
_BATCH = 1000  # rows per update from a regular file once nothing is left to report early


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``stl monitor`` after FORMULA_OR_SPEC (``-p`` is added by the caller)."""
    p.add_argument("trace", metavar="TRACE", nargs="?", default="-",
                   help="CSV file with a header row, or - for standard input (the default)")
    add_time_base(p, "stream")
    p.add_argument("--json", action="store_true", help="print one JSON object per event")
    p.add_argument("--follow", action="store_true",
                   help="keep reading TRACE as it grows (like tail -f); end with --idle or Ctrl-C")
    p.add_argument("--idle", type=positive_float, metavar="SECONDS",
                   help="with --follow: end the stream after SECONDS without a new row")
    p.add_argument("--keep-going", action="store_true",
                   help="skip a bad row with a warning instead of stopping with status 2")
    p.add_argument("--early", action="store_true",
                   help="also print each verdict as soon as it is certain, before its robustness "
                   "is final (from the intervals of values still possible, docs/online.md)")


def run(
    args: argparse.Namespace,
    requirements: Sequence[tuple[str, Formula]],
    check_signals: Callable[[Formula, Sequence[str]], None],
) -> int:
    """Monitor the stream ``args.trace`` against ``requirements`` (name, formula).

    ``check_signals(formula, columns)`` raises the caller's error for a signal the stream lacks.
    Returns the exit status (0 satisfied, 1 violated); bad input raises ``STLError``.
    """
    if args.idle is not None and not args.follow:
        raise TraceError("--idle needs --follow")
    if args.follow and args.trace == "-":
        raise TraceError("--follow needs a file name, not - (a pipe is followed anyway)")
    reports = [_Requirement(name, formula, args.interpolation, args.early)
               for name, formula in requirements]
    out = _Printer(args.json)
    with _open(args.trace) as (source, stream):
        lines = _lines(stream, follow=args.follow, idle=args.idle)
        header_line, header = _header(lines, source)
        names = parse_csv_header(header, header_line, source)
        if args.time_column not in names and args.dt is None:
            raise TraceError(
                f"no column named {args.time_column!r} (columns: {', '.join(names)}); "
                "name the time column with --time-column or give the sampling period with --dt",
                source=source, line=header_line,
            )
        signals = [n for n in names if n != args.time_column]
        for r in reports:
            check_signals(r.formula, signals)
        feed = _Feed(reports, names, args, source, out)
        # Rows go one at a time while something may still be reported (so that "decided at"
        # is exact), then, from a regular file read to its end, in blocks.
        blocks = _is_regular(stream) and not args.follow
        batch = 1
        for lineno, raw in lines:
            feed.row(lineno, raw)
            if len(feed.pending) >= batch:
                feed.flush()
                if blocks and batch == 1 and all(r.done for r in reports):
                    batch = _BATCH
        feed.flush()
    if not feed.count:
        raise TraceError("no data rows after the header", source=source, line=header_line)
    for r in reports:
        out.events(r, r.monitor.finish(), feed.last_time, final=True)
    out.end(source, feed, reports)
    return 0 if all(r.satisfied for r in reports) else 1


# ---------------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------------


class _open:
    """``(source name, binary stream)`` of a path or ``-``, closed on exit if we opened it."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.stream: IO[bytes] | None = None

    def __enter__(self) -> tuple[str, IO[bytes]]:
        if self.path == "-":
            return "<stdin>", sys.stdin.buffer
        try:
            self.stream = open(self.path, "rb")  # noqa: SIM115 - closed by __exit__
        except OSError as err:
            raise TraceError(f"cannot read trace: {err.strerror or err}", source=self.path) from None
        return self.path, self.stream

    def __exit__(self, *exc: Any) -> None:
        if self.stream is not None:
            self.stream.close()


def _is_regular(stream: IO[bytes]) -> bool:
    try:
        return stat.S_ISREG(os.fstat(stream.fileno()).st_mode)
    except (OSError, ValueError, AttributeError):
        return False


def _lines(stream: IO[bytes], *, follow: bool, idle: float | None) -> Iterator[tuple[int, bytes]]:
    """``(file line, bytes)`` of each complete line as it arrives; a last unterminated line too.

    ``readline`` returns as soon as a line is there (pipes are not read ahead), so a verdict is
    never held back by buffering. With ``follow``, end of file means "wait for more".
    """
    lineno = 0
    partial = b""
    quiet_since = _time.monotonic()
    while True:
        chunk = stream.readline()
        if chunk:
            partial += chunk
            if not partial.endswith(b"\n"):
                continue  # a line still being written (--follow), or the last one
            lineno += 1
            yield lineno, partial
            partial = b""
            quiet_since = _time.monotonic()
            continue
        if not follow:
            break
        if idle is not None and _time.monotonic() - quiet_since >= idle:
            break
        _time.sleep(0.05)
    if partial:
        yield lineno + 1, partial


def _header(lines: Iterator[tuple[int, bytes]], source: str) -> tuple[int, bytes]:
    for lineno, raw in lines:
        if raw.strip() and raw.strip() != b"\xef\xbb\xbf":
            return lineno, raw
    raise TraceError(
        "empty trace: expected a header row naming the columns (e.g. 'time,x')", source=source
    )


class _Requirement:
    """One requirement's monitor and what has been reported about it."""

    def __init__(self, name: str, formula: Formula, interpolation: str, early: bool) -> None:
        self.name = name
        self.formula = formula
        self.monitor = Monitor(formula, interpolation=interpolation, intervals=early)
        self.robustness: float | None = None  # at the first sample, once final
        self.decided_at: float | None = None
        self.at_end = False
        self.first_violation: float | None = None
        # With --early: the verdict is reported once certain (None: not yet, or not asked).
        self.certain = not early

    @property
    def satisfied(self) -> bool:
        return self.robustness is not None and self.robustness >= 0  # NaN is a violation

    @property
    def done(self) -> bool:
        """Nothing more to report before the end of the stream."""
        return self.robustness is not None and self.first_violation is not None and self.certain


class _Feed:
    """Parses rows, batches them and feeds every requirement's monitor."""

    def __init__(self, reports: list[_Requirement], names: list[str], args: argparse.Namespace,
                 source: str, out: _Printer) -> None:
        self.reports = reports
        self.names = names
        self.dt = args.dt
        self.tcol = names.index(args.time_column) if args.time_column in names else None
        self.time_column = args.time_column
        self.columns = {n: k for k, n in enumerate(names) if n != args.time_column}
        self.keep_going = args.keep_going
        self.source = source
        self.out = out
        self.pending: list[tuple[int, float, list[float]]] = []
        self.count = 0
        self.first_time: float | None = None
        self.last_time = -math.inf
        self.skipped = 0

    def row(self, lineno: int, raw: bytes) -> None:
        try:
            values = parse_csv_row(raw, self.names, lineno, self.source)
            if values is None:
                return
            if self.dt is not None:
                t = (self.count + len(self.pending)) * self.dt
            else:
                t = values[self.tcol]
                if not t > self.last_time:
                    raise TraceError(
                        f"column {self.time_column!r}: time must be strictly increasing, "
                        f"but {t:.15g} follows {self.last_time:.15g}",
                        source=self.source, line=lineno, column=self.tcol + 1,
                    )
        except TraceError as err:
            self._bad(err)
            return
        self.pending.append((lineno, t, values))
        self.last_time = t

    def flush(self) -> None:
        rows, self.pending = self.pending, []
        if not rows:
            return
        try:
            self._update(rows)
        except TraceError:
            if len(rows) == 1:
                raise
            # A refused block changes no monitor: feed its rows one by one to find the bad one.
            for row in rows:
                self._update([row])


    def _update(self, rows: list[tuple[int, float, list[float]]]) -> None:
        times = [t for _, t, _ in rows]
        signals = {n: [v[k] for _, _, v in rows] for n, k in self.columns.items()}
        try:
            prepared = [r.monitor.prepare(times, signals) for r in self.reports]
        except TraceError as err:
            # Nothing was fed: the row (or the block, retried row by row) is refused by all.
            if len(rows) > 1:
                raise
            self._bad(TraceError(err.message, source=self.source, line=rows[0][0]))
            return
        chunks = [r.monitor.commit(p) for r, p in zip(self.reports, prepared)]
        if self.first_time is None:
            self.first_time = times[0]
        self.count += len(rows)
        for r, chunk in zip(self.reports, chunks):
            self.out.events(r, chunk, times[-1], final=False)

    def _bad(self, err: TraceError) -> None:
        if not self.keep_going:
            raise err
        self.skipped += 1
        print(f"{_PROG}: warning: skipped row: {err}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------------
# Reporting
# ---------------------------------------------------------------------------------------------


class _Printer:
    """Table lines or JSON lines, flushed at once so that a reader of the pipe sees them."""

    def __init__(self, as_json: bool) -> None:
        self.as_json = as_json

    def _emit(self, text: str, record: dict[str, Any]) -> None:
        print(json.dumps(record) if self.as_json else text, flush=True)

    def events(self, r: _Requirement, chunk: Any, now: float, *, final: bool) -> None:
        if not r.certain and r.robustness is None and chunk.pending is not None:
            self._early(r, chunk.pending, now)
        if not len(chunk):
            return
        if r.robustness is None:
            r.certain = True
            r.robustness = float(chunk.robustness[0])
            r.decided_at, r.at_end = now, final
            verdict = "satisfied" if r.satisfied else "violated"
            when = "at the end of the stream (windows cut)" if final else f"at t = {_num(now)}"
            self._emit(
                f"{r.name}: {verdict} (robustness {_num(r.robustness)}), decided {when}",
                {"event": "verdict", "requirement": r.name, "satisfied": r.satisfied,
                 "robustness": json_number(r.robustness), "decided_at": now, "at_end": final},
            )
        if r.first_violation is None:
            rho = chunk.robustness
            neg = (rho < 0).nonzero()[0]
            if neg.size:
                t = float(chunk.time[neg[0]])
                r.first_violation = t
                self._emit(
                    f"{r.name}: fails from t = {_num(t)} (robustness {_num(float(rho[neg[0]]))}), "
                    f"known at t = {_num(now)}",
                    {"event": "violation", "requirement": r.name, "time": t,
                     "robustness": json_number(float(rho[neg[0]])), "known_at": now},
                )

    def _early(self, r: _Requirement, pending: Any, now: float) -> None:
        """The verdict at the first sample, once its interval lies on one side of 0."""
        if not len(pending):
            return
        lower, upper = float(pending.lower[0]), float(pending.upper[0])
        if upper < 0 or lower >= 0:
            r.certain = True
            satisfied = lower >= 0
            bound = f">= {_num(lower)}" if satisfied else f"<= {_num(upper)}"
            self._emit(
                f"{r.name}: will be {'satisfied' if satisfied else 'violated'} "
                f"(robustness {bound}), certain at t = {_num(now)}",
                {"event": "certain", "requirement": r.name, "satisfied": satisfied,
                 "lower": json_number(lower), "upper": json_number(upper), "known_at": now},
            )

    def end(self, source: str, feed: _Feed, reports: list[_Requirement]) -> None:
        satisfied = all(r.satisfied for r in reports)
        if self.as_json:
            print(json.dumps({
                "event": "end", "samples": feed.count, "skipped": feed.skipped,
                "satisfied": satisfied,
                "requirements": [
                    {"name": r.name, "formula": str(r.formula), "satisfied": r.satisfied,
                     "robustness": json_number(r.robustness),
                     "first_violation": json_number(r.first_violation)}
                    for r in reports
                ],
            }), flush=True)
            return
        skipped = f", {feed.skipped} bad row(s) skipped" if feed.skipped else ""
        print(f"{source}: {feed.count} samples, t = {_num(feed.first_time or 0.0)} .. "
              f"{_num(feed.last_time)}{skipped}")
        if satisfied:
            print(f"SATISFIED: all {len(reports)} requirement(s) hold", flush=True)
        else:
            bad = ", ".join(r.name for r in reports if not r.satisfied)
            print(f"VIOLATED: {sum(not r.satisfied for r in reports)} of {len(reports)} "
                  f"requirement(s) fail ({bad})", flush=True)
