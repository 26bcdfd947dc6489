"""Reading and validating traces: CSV files (or stdin) and in-memory arrays.

A trace is a set of signals sampled at strictly increasing timestamps ``time[0..T-1]``
(see ``docs/semantics.md``). :func:`read_csv` reads one from a CSV file with a header row;
:func:`trace_from_arrays` builds one from arrays. Both validate the same things and raise
:class:`~stl.errors.TraceError` with the file name, the 1-based file line and the 1-based
column number, so that ``str(err)`` reads ``file:line:col: message``.

The CSV reader parses the whole file in bulk with NumPy (about half a second for a million
rows of three columns); only when the bulk checks fail does it rescan the file line by line
to report the first error precisely.

Example:
    >>> import io
    >>> tr = read_csv(io.StringIO("time,x\\n0,1.5\\n0.5,2\\n"))
    >>> tr.time.tolist(), tr.signals["x"].tolist(), len(tr)
    ([0.0, 0.5], [1.5, 2.0], 2)
"""

from __future__ import annotations

import io
import math
import os
import sys
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from stl._names import listing
from stl._output import short
from stl.errors import TraceError

__all__ = [
    "FORMATS", "Trace", "parse_csv_header", "parse_csv_row", "read_csv", "read_trace",
    "trace_from_arrays",
]

FORMATS = ("csv", "parquet", "feather")
"""Trace file formats; Parquet and Feather need the optional ``[arrow]`` extra (pyarrow)."""

_EXTENSIONS = {".parquet": "parquet", ".pq": "parquet", ".feather": "feather",
               ".arrow": "feather", ".ipc": "feather"}


@dataclass(frozen=True, eq=False)
class Trace:
    """Signals sampled at strictly increasing timestamps.

    Attributes:
        time: timestamps, shape ``[T]``, ``float64``, strictly increasing, finite.
        signals: signal name -> values, each of shape ``[T]``, ``float64``, finite.
            Insertion order is the column order of the source.
        source: where the trace came from (a file name, ``"<stdin>"``, ``"<arrays>"``).

    The arrays are read-only, so a trace can be shared freely.

    Example:
        >>> tr = trace_from_arrays({"x": [0.0, 1.0, 4.0]}, dt=0.5)
        >>> tr.time.tolist(), tr.duration, tr.names
        ([0.0, 0.5, 1.0], 1.0, ('x',))
    """

    time: np.ndarray
    signals: dict[str, np.ndarray]
    source: str = "<arrays>"

    def __len__(self) -> int:
        return int(self.time.shape[0])

    @property
    def names(self) -> tuple[str, ...]:
        """Signal names, in column order."""
        return tuple(self.signals)

    @property
    def duration(self) -> float:
        """``time[-1] - time[0]`` (0 for a one-sample trace)."""
        with np.errstate(over="ignore"):  # stamps of +-1e308: inf, as the real span is too
            return float(self.time[-1] - self.time[0])


# ---------------------------------------------------------------------------------------------
# Any format
# ---------------------------------------------------------------------------------------------


def read_trace(
    path_or_dash: str | os.PathLike[str] | TextIO | io.BufferedIOBase,
    *,
    format: str | None = None,
    time_column: str = "time",
    dt: float | None = None,
) -> Trace:
    """Read a trace from a CSV, Parquet or Feather (Arrow IPC) file.

    The format is ``format`` if given, else the file's extension (``.parquet``/``.pq``,
    ``.feather``/``.arrow``/``.ipc``; anything else, and standard input, is CSV). Every format
    follows the rules of :func:`read_csv`: one column per signal plus ``time_column`` (or
    ``dt``), numbers only (integer or floating columns), no missing values, finite values,
    strictly increasing time, non-empty and distinct column names. Errors in Parquet and
    Feather files name the 1-based data row instead of a file line.

    Args:
        path_or_dash: a file path, ``"-"`` for standard input, or an open stream.
        format: ``"csv"``, ``"parquet"`` or ``"feather"``; ``None`` guesses from the extension.
        time_column: name of the timestamp column.
        dt: uniform sampling period, used when there is no time column (or to override it).

    Raises:
        TraceError: as :func:`read_csv`; an unknown ``format``; a Parquet or Feather file
            without pyarrow installed (the message names the ``[arrow]`` extra) or that pyarrow
            cannot read.

    Example:
        >>> import io
        >>> read_trace(io.StringIO("time,x\\n0,1\\n1,2\\n"), format="csv").signals["x"].tolist()
        [1.0, 2.0]
    """
    fmt = format if format is not None else _format_of(path_or_dash)
    if fmt not in FORMATS:
        raise TraceError(f"unknown trace format {fmt!r} (known: {', '.join(FORMATS)})")
    if fmt == "csv":
        return read_csv(path_or_dash, time_column=time_column, dt=dt)
    from stl import _arrow

    source, data = _read_bytes(path_or_dash)
    _check_dt(dt, source)
    names, columns = _arrow.read_table(data, fmt, source)
    if not names:
        raise TraceError("the file has no columns", source=source)
    _check_names(names, source)
    if time_column not in names and dt is None:
        raise _no_time_column(time_column, names, source)
    values = [_arrow.column_values(c, n, i, source) for i, (n, c) in enumerate(zip(names, columns), 1)]
    if values[0].shape[0] == 0:
        raise TraceError("no data rows", source=source)
    for col, (name, v) in enumerate(zip(names, values), start=1):
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            k = int(bad[0])
            raise TraceError(
                f"row {k + 1}, column {name!r} (column {col}): {v[k]} is not a finite number",
                source=source,
            )
    return _make_trace(values, None, names, time_column, dt, source)


def _format_of(obj: Any) -> str:
    if isinstance(obj, (str, os.PathLike)) and str(obj) != "-":
        return _EXTENSIONS.get(Path(obj).suffix.lower(), "csv")
    return "csv"


# ---------------------------------------------------------------------------------------------
# CSV
# ---------------------------------------------------------------------------------------------


def read_csv(
    path_or_dash: str | os.PathLike[str] | TextIO | io.BufferedIOBase,
    *,
    time_column: str = "time",
    dt: float | None = None,
) -> Trace:
    """Read a trace from a comma-separated file with a header row.

    The first line names the columns; every following non-blank line holds one sample, one
    number per column. The column named ``time_column`` gives the timestamps; without such a
    column give ``dt`` and the samples are taken ``dt`` apart from time 0. With ``dt`` given,
    a ``time_column`` that is present is still not a signal, but its values are replaced by
    ``0, dt, 2 dt, ...``.

    Args:
        path_or_dash: a file path, ``"-"`` for standard input, or an open text or binary stream.
        time_column: name of the timestamp column.
        dt: uniform sampling period, used when there is no time column (or to override it).

    Returns:
        the :class:`Trace`; every other column becomes a signal of shape ``[T]``.

    Raises:
        TraceError: missing or unreadable file, empty file, no header, duplicate or empty
            column names, a row with the wrong number of fields, a value that is not a number
            or is NaN or infinite, no time column and no ``dt``, time not strictly increasing,
            a bad ``dt``. ``err.source`` is the file name, ``err.line`` the 1-based file line,
            ``err.column`` the 1-based column number.

    Example:
        >>> import io
        >>> read_csv(io.StringIO("x,y\\n1,2\\n3,4\\n"), dt=0.1).time.tolist()
        [0.0, 0.1]
        >>> read_csv(io.StringIO("time,x\\n0,1\\n1,oops\\n"))
        Traceback (most recent call last):
        ...
        stl.errors.TraceError: <stream>:3:2: column 'x': 'oops' is not a number
    """
    source, data = _read_bytes(path_or_dash)
    _check_dt(dt, source)
    header, body, header_line = _split_header(data, source)
    names = _parse_header(header, header_line, source)
    if time_column not in names and dt is None:
        raise _no_time_column(time_column, names, source, header_line)
    columns, lines = _parse_body(body, len(names), names, header_line, source)
    return _make_trace(columns, lines, names, time_column, dt, source)


def _no_time_column(time_column: str, names: list[str], source: str, line: int | None = None):
    return TraceError(
        f"no column named {time_column!r} (columns: {listing(names)}); "
        "name the time column with --time-column or give the sampling period with --dt",
        source=source,
        line=line,
    )


def _read_bytes(obj: Any) -> tuple[str, bytes]:
    """The source name and the raw bytes of a path, ``-`` or an open stream."""
    if isinstance(obj, (str, os.PathLike)) and str(obj) == "-":
        obj = sys.stdin
    if isinstance(obj, (str, os.PathLike)):
        source = str(obj)
        try:
            return source, Path(obj).read_bytes()
        except FileNotFoundError:
            raise TraceError("no such trace file", source=source) from None
        except IsADirectoryError:
            raise TraceError("is a directory, not a trace file", source=source) from None
        except OSError as exc:
            raise TraceError(f"cannot read trace file: {exc.strerror or exc}", source=source) from None
    if obj is sys.stdin or obj is sys.__stdin__:
        source = "<stdin>"
    else:
        name = getattr(obj, "name", None)
        source = name if isinstance(name, str) and name else "<stream>"
    # Prefer the underlying binary buffer: it skips decoding a large file to str and back.
    buffer = getattr(obj, "buffer", None)
    try:
        raw = buffer.read() if buffer is not None else obj.read()
    except OSError as exc:
        raise TraceError(f"cannot read trace: {exc.strerror or exc}", source=source) from None
    return source, raw.encode("utf-8") if isinstance(raw, str) else bytes(raw)


def _check_dt(dt: float | None, source: str) -> None:
    if dt is not None and not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise TraceError(f"the sampling period dt must be a positive number, got {dt!r}", source=source)


def _split_header(data: bytes, source: str) -> tuple[bytes, memoryview, int]:
    """Split off the header; returns (header, body, file line of the header).

    The body is a view of ``data``: copying a large file's body costs as much as parsing it.
    """
    if data.startswith(b"\xef\xbb\xbf"):  # UTF-8 byte-order mark, as spreadsheets write it
        data = data[3:]
    if b"\r" in data:
        data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    if not data or data.isspace():
        raise TraceError(
            "empty trace file: expected a header row naming the columns (e.g. 'time,x')",
            source=source,
        )
    # Leading blank lines are allowed; the header is the first non-blank line.
    stripped = data.lstrip(b" \t\n")
    skipped = data[: len(data) - len(stripped)].count(b"\n")
    end = stripped.find(b"\n")
    if end < 0:
        return stripped, memoryview(b""), skipped + 1
    return stripped[:end], memoryview(stripped)[end + 1 :], skipped + 1


def _parse_header(header: bytes, line: int, source: str) -> list[str]:
    text = header.decode("utf-8", errors="replace")
    names = [_unquote(f.strip()) for f in text.split(",")]
    if all(_is_number(n) for n in names):
        raise TraceError(
            f"the first row must be a header naming the columns, got {text.strip()!r}",
            source=source,
            line=line,
        )
    _check_names(names, source, line)
    return names


def _check_names(names: list[str], source: str, line: int | None = None) -> None:
    """Every column name non-empty and distinct (``line``: the header's, for a CSV)."""
    seen: dict[str, int] = {}
    for col, name in enumerate(names, start=1):
        if not name:
            raise TraceError(f"column {col} has an empty name in the header", source=source, line=line, column=col)
        if name in seen:
            raise TraceError(
                f"duplicate column name {name!r} (also column {seen[name]})",
                source=source,
                line=line,
                column=col,
            )
        seen[name] = col


def _unquote(name: str) -> str:
    if len(name) >= 2 and name[0] == name[-1] and name[0] in "\"'":
        return name[1:-1].strip()
    return name


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _parse_body(
    body: memoryview, ncols: int, names: list[str], header_line: int, source: str
) -> tuple[list[np.ndarray], np.ndarray]:
    """The ``ncols`` columns (each ``[T]``) and the file line of each row, ``[T]``."""
    end = len(body)
    while end and body[end - 1] in b" \t\n\r\x0b\x0c":  # rstrip without copying a large body
        end -= 1
    if not end:
        raise TraceError("no data rows after the header", source=source, line=header_line)
    from stl import _arrow

    # pyarrow refuses blank and quoted fields itself (then None), so it goes first.
    columns = _arrow.csv_columns(body[:end], ncols)
    if columns is None:
        body = bytes(body[:end])
        # A field of blanks is an empty value, but NumPy's bulk parser reads it as -1.
        blank = _has_blank_field(body, end)
        values = None if blank else _parse_body_fast(body, ncols)
        if values is None:
            values, lines = _parse_body_slow(body, ncols, names, header_line + 1, source)
            return [values[:, c] for c in range(ncols)], lines
        columns = [values[:, c] for c in range(ncols)]
    nrows = columns[0].shape[0]
    return columns, np.arange(header_line + 1, header_line + 1 + nrows)


def _has_blank_field(body: bytes, end: int) -> bool:
    """True if some field of ``body[:end]`` is made of spaces and tabs only.

    O(number of blanks): bodies without any (the usual case) cost one scan; otherwise each
    run of blanks is checked for a separator (or the body's edge) on both sides.
    """
    if body.find(b" ", 0, end) < 0 and body.find(b"\t", 0, end) < 0:
        return False
    buf = np.frombuffer(body, dtype=np.uint8, count=end)
    ws = np.flatnonzero((buf == ord(" ")) | (buf == ord("\t")))
    first = np.concatenate(([True], np.diff(ws) != 1))  # each run of blanks, its first and
    last = np.concatenate((np.diff(ws) != 1, [True]))  # last byte
    starts, stops = ws[first], ws[last]
    sep = np.zeros(256, dtype=bool)
    sep[[ord(","), ord("\n")]] = True
    before = np.where(starts > 0, sep[buf[np.maximum(starts - 1, 0)]], True)
    after = np.where(stops < end - 1, sep[buf[np.minimum(stops + 1, end - 1)]], True)
    return bool(np.any(before & after))


def _parse_body_fast(body: bytes, ncols: int) -> np.ndarray | None:
    """Parse in bulk; ``None`` if anything looks off (the slow path then says what)."""
    if b"\n\n" in body or b"_" in body:  # blank lines shift line numbers; float() accepts '1_0'
        return None
    buf = np.frombuffer(body, dtype=np.uint8)
    newlines = np.flatnonzero(buf == ord("\n"))
    nrows = newlines.size + 1
    if ncols > 1:
        # Each row must hold exactly ncols-1 commas: with the right total, it is enough that
        # the i-th group of ncols-1 commas lies between the i-th row's start and end.
        commas = np.flatnonzero(buf == ord(","))
        if commas.size != nrows * (ncols - 1):
            return None
        groups = commas.reshape(nrows, ncols - 1)
        starts = np.concatenate(([-1], newlines))
        ends = np.concatenate((newlines, [buf.size]))
        if not (np.all(groups[:, 0] > starts) and np.all(groups[:, -1] < ends)):
            return None
    elif b"," in body:
        return None
    # np.fromstring (text mode) is several times faster than splitting into 3M byte strings;
    # on unparsable text it stops early with a warning (or, in newer NumPy, an error).
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            flat = np.fromstring(body.replace(b"\n", b","), dtype=np.float64, sep=",")
        except ValueError:
            return None
    if caught or flat.size != nrows * ncols:
        return None
    values = flat.reshape(nrows, ncols)
    if not np.all(np.isfinite(values)):
        return None
    return values


def _parse_body_slow(
    body: bytes, ncols: int, names: list[str], first_line: int, source: str
) -> tuple[np.ndarray, np.ndarray]:
    """Parse line by line, raising at the first bad row or value with its exact location."""
    rows: list[list[float]] = []
    lines: list[int] = []
    for lineno, raw in enumerate(body.split(b"\n"), start=first_line):
        row = parse_csv_row(raw, names, lineno, source)
        if row is not None:
            rows.append(row)
            lines.append(lineno)
    return np.array(rows, dtype=np.float64).reshape(len(rows), ncols), np.array(lines)


def parse_csv_header(header: bytes, line: int, source: str) -> list[str]:
    """The column names of a CSV header row (for readers of a stream, row by row).

    Raises:
        TraceError: a row of numbers, an empty or a duplicate name (with its line and column).

    Example:
        >>> parse_csv_header(b"time, x,'y'", 1, "<stdin>")
        ['time', 'x', 'y']
    """
    if header.startswith(b"\xef\xbb\xbf"):  # UTF-8 byte-order mark, as spreadsheets write it
        header = header[3:]
    return _parse_header(header.rstrip(b"\r\n"), line, source)


def parse_csv_row(raw: bytes, names: list[str], lineno: int, source: str) -> list[float] | None:
    """One data row of a CSV file: a finite number per column, or ``None`` for a blank line.

    Raises:
        TraceError: the wrong number of fields, an empty value, a value that is not a finite
            number; ``err.line`` is ``lineno``, ``err.column`` the 1-based column.

    Example:
        >>> parse_csv_row(b"0.5, 2\\n", ["time", "x"], 2, "<stdin>")
        [0.5, 2.0]
        >>> parse_csv_row(b"1,oops", ["time", "x"], 3, "<stdin>")
        Traceback (most recent call last):
        ...
        stl.errors.TraceError: <stdin>:3:2: column 'x': 'oops' is not a number
    """
    if not raw.strip():
        return None
    ncols = len(names)
    fields = raw.rstrip(b"\r\n").split(b",")
    if len(fields) != ncols:
        raise TraceError(
            f"expected {ncols} fields, got {len(fields)}", source=source, line=lineno
        )
    row = []
    for col, field in enumerate(fields, start=1):
        text = field.decode("utf-8", errors="replace").strip()
        where = {"source": source, "line": lineno, "column": col}
        if not text:
            raise TraceError(f"column {names[col - 1]!r}: empty value", **where)
        try:
            if "_" in text or not text.isascii():  # float() also reads '1_0' and '１'
                raise ValueError(text)
            value = float(text)
        except ValueError:
            hint = "" if text.isascii() else " (numbers are written with ASCII digits)"
            raise TraceError(
                f"column {names[col - 1]!r}: {text!r} is not a number{hint}", **where
            ) from None
        if not math.isfinite(value):
            raise TraceError(
                f"column {names[col - 1]!r}: {text!r} is not a finite number", **where
            )
        row.append(value)
    return row


def _make_trace(
    columns: list[np.ndarray],
    lines: np.ndarray | None,
    names: list[str],
    time_column: str,
    dt: float | None,
    source: str,
) -> Trace:
    """The trace of parsed columns; ``lines`` are the rows' file lines (``None``: no lines,
    errors name the 1-based row)."""
    nrows = columns[0].shape[0]
    signals = {
        name: np.ascontiguousarray(columns[col])
        for col, name in enumerate(names)
        if name != time_column
    }
    if dt is not None:
        with np.errstate(over="ignore"):
            time = np.arange(nrows, dtype=np.float64) * float(dt)
        if not math.isfinite(time[-1]):
            raise TraceError(
                f"the sampling period dt = {dt!r} over {nrows} samples puts the last time stamp "
                "beyond the largest float; rescale time",
                source=source,
            )
    else:
        tcol = names.index(time_column)
        time = np.ascontiguousarray(columns[tcol])
        with np.errstate(over="ignore"):  # +-1e308 stamps: the difference is inf, still > 0
            bad = np.flatnonzero(np.diff(time) <= 0)
        if bad.size:
            k = int(bad[0]) + 1
            message = (
                f"column {time_column!r}: time must be strictly increasing, "
                f"but {_fmt(time[k])} follows {_fmt(time[k - 1])}"
            )
            if lines is None:
                raise TraceError(f"row {k + 1}, {message}", source=source)
            raise TraceError(message, source=source, line=int(lines[k]), column=tcol + 1)
    return _freeze(time, signals, source)


def _fmt(value: float) -> str:
    return short(value, 15)


def _freeze(time: np.ndarray, signals: dict[str, np.ndarray], source: str) -> Trace:
    time.setflags(write=False)
    for arr in signals.values():
        arr.setflags(write=False)
    return Trace(time=time, signals=signals, source=source)


# ---------------------------------------------------------------------------------------------
# Arrays
# ---------------------------------------------------------------------------------------------


def trace_from_arrays(
    signals: Mapping[str, Any],
    time: Any = None,
    dt: float | None = None,
    *,
    source: str = "<arrays>",
) -> Trace:
    """Build a validated :class:`Trace` from arrays.

    Args:
        signals: signal name -> values of shape ``[T]`` (anything ``np.asarray`` takes).
        time: strictly increasing timestamps of shape ``[T]``. Give ``time`` or ``dt``, not
            both; with neither the samples are 1 apart from time 0.
        dt: uniform sampling period.
        source: name used in error messages and kept on the trace.

    Returns:
        a :class:`Trace` holding ``float64`` read-only copies.

    Raises:
        TraceError: no signals, a value that is not a number, not 1-D, lengths that differ,
            NaN or infinite values, time not strictly increasing, both or a bad ``dt``.

    Example:
        >>> trace_from_arrays({"x": [1, 2]}, time=[0.0, 0.25]).time.tolist()
        [0.0, 0.25]
        >>> trace_from_arrays({"x": [1, float("nan")]})
        Traceback (most recent call last):
        ...
        stl.errors.TraceError: <arrays>: signal 'x': sample 1 is nan, not a finite number
    """
    if time is not None and dt is not None:
        raise TraceError("give time or dt, not both", source=source)
    _check_dt(dt, source)
    if not signals:
        raise TraceError("a trace needs at least one signal", source=source)
    arrays = {str(name): _as_series(f"signal {name!r}", v, source) for name, v in signals.items()}
    lengths = {name: a.shape[0] for name, a in arrays.items()}
    if len(set(lengths.values())) > 1:
        listing = ", ".join(f"{n}: {k}" for n, k in lengths.items())
        raise TraceError(f"signals must all have the same length, got {listing}", source=source)
    nrows = next(iter(lengths.values()))
    if time is None:
        t = np.arange(nrows, dtype=np.float64) * (1.0 if dt is None else float(dt))
    else:
        t = _as_series("time", time, source)
        if t.shape[0] != nrows:
            raise TraceError(f"time has {t.shape[0]} samples but the signals have {nrows}", source=source)
        with np.errstate(over="ignore"):
            bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            k = int(bad[0]) + 1
            raise TraceError(
                f"time must be strictly increasing, but time[{k}] = {_fmt(t[k])} "
                f"follows time[{k - 1}] = {_fmt(t[k - 1])}",
                source=source,
            )
    return _freeze(t, arrays, source)


def _as_series(what: str, value: Any, source: str) -> np.ndarray:
    """A fresh 1-D, non-empty, finite float64 copy of ``value``."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TraceError(f"{what}: not an array of numbers ({exc})", source=source) from None
    if arr.ndim != 1:
        raise TraceError(f"{what}: expected shape [T], got {list(arr.shape)}", source=source)
    if arr.shape[0] == 0:
        raise TraceError(f"{what}: no samples", source=source)
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        k = int(bad[0])
        raise TraceError(f"{what}: sample {k} is {arr[k]}, not a finite number", source=source)
    return arr
