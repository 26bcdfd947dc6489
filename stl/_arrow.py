"""pyarrow-backed trace reading: Parquet and Feather files, and a fast path for large CSVs.

pyarrow is optional (``pip install 'stl-adversarial[arrow]'``). Without it, reading a Parquet
or Feather file raises a :class:`~stl.errors.TraceError` naming the extra, and CSV files are
read by NumPy alone (:mod:`stl.traces`).

The CSV fast path accepts a body only if pyarrow parses every field as a float64 and every
value is finite; anything else (a quoted field, a missing value, a stray word, NaN...) returns
``None`` and :mod:`stl.traces` reads the file itself, so results and error messages are the
same with or without pyarrow. pyarrow's float parser accepts a subset of what ``float()``
accepts and rounds correctly, as ``float()`` does.

Example:
    >>> available() in (True, False)
    True
"""

from __future__ import annotations

import importlib.util
from typing import Any

import numpy as np

from stl.errors import TraceError

__all__ = ["available", "csv_columns", "read_table"]

EXTRA = "arrow"
FORMATS = ("parquet", "feather")


def available() -> bool:
    """True if pyarrow can be imported (without importing it)."""
    return importlib.util.find_spec("pyarrow") is not None


def _require(fmt: str, source: str) -> Any:
    try:
        import pyarrow
    except ImportError:
        raise TraceError(
            f"reading {fmt.capitalize()} traces needs pyarrow: "
            f"pip install 'stl-adversarial[{EXTRA}]' (or pip install pyarrow)",
            source=source,
        ) from None
    return pyarrow


def read_table(data: bytes, fmt: str, source: str) -> tuple[list[str], list[Any]]:
    """Column names and pyarrow columns of a Parquet or Feather file held in ``data``.

    Raises:
        TraceError: pyarrow missing (naming the extra), or a file pyarrow cannot read as ``fmt``.
    """
    pa = _require(fmt, source)
    reader = pa.BufferReader(data)
    try:
        if fmt == "parquet":
            import pyarrow.parquet as pq

            # ParquetFile, not read_table: read_table goes through pyarrow.dataset, which
            # imports pandas (0.2 s) for a single file that ParquetFile reads the same.
            table = pq.ParquetFile(reader).read()
        else:
            import pyarrow.feather as pf

            table = pf.read_table(reader)
    except (pa.ArrowException, OSError, ValueError) as exc:
        what = "Parquet" if fmt == "parquet" else "Feather (Arrow IPC)"
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise TraceError(f"not a readable {what} file ({first})", source=source) from None
    return [str(n) for n in table.column_names], [table.column(i) for i in range(table.num_columns)]


def column_values(column: Any, name: str, col: int, source: str) -> np.ndarray:
    """A numeric pyarrow column as a float64 array; nulls and other types are errors.

    The row number of a null is 1-based, like a CSV's data rows.
    """
    import pyarrow as pa

    kind = column.type
    if not (pa.types.is_integer(kind) or pa.types.is_floating(kind)):
        raise TraceError(
            f"column {name!r} (column {col}) holds {kind}, not numbers", source=source
        )
    if column.null_count:
        row = int(np.flatnonzero(column.is_null().to_numpy(zero_copy_only=False))[0]) + 1
        raise TraceError(f"row {row}, column {name!r} (column {col}): empty value (null)", source=source)
    return _float64(column)


def _float64(column: Any) -> np.ndarray:
    """A null-free integer or floating pyarrow (chunked) array as one float64 array.

    Read from the chunks' data buffers: pyarrow's own ``to_numpy`` imports pandas when pandas
    is installed, which costs more than reading a million-row file.
    """
    import pyarrow as pa

    chunks = getattr(column, "chunks", [column])
    kind = column.type
    code = "f" if pa.types.is_floating(kind) else "i" if pa.types.is_signed_integer(kind) else "u"
    dtype = np.dtype(f"={code}{kind.bit_width // 8}")
    parts = [
        np.frombuffer(c.buffers()[1], dtype=dtype, count=len(c), offset=c.offset * dtype.itemsize)
        for c in chunks
        if len(c)
    ]
    if not parts:
        return np.zeros(0)
    if len(parts) == 1:
        return parts[0].astype(np.float64)  # a copy: the file's buffer is not kept alive
    return np.concatenate(parts, dtype=np.float64)


# Below this size importing pyarrow costs more than NumPy's parse.
CSV_MIN_BYTES = 4 << 20


def csv_columns(body: bytes | memoryview, ncols: int) -> list[np.ndarray] | None:
    """The ``ncols`` float64 columns of the header-less CSV ``body``, or ``None``.

    ``None`` (fall back) when pyarrow is missing, the body is small, or anything does not
    parse as a finite float64 field by field (the caller's own reader then finds the error).
    pyarrow refuses a quoted field (quotes are plain characters here, never a number), a
    blank one, and a blank line (a row of too few fields), so each of those falls back too.
    """
    if len(body) < CSV_MIN_BYTES or not available():
        return None
    import pyarrow as pa
    import pyarrow.csv as pc

    names = [f"c{i}" for i in range(ncols)]
    try:
        table = pc.read_csv(
            pa.BufferReader(body),
            read_options=pc.ReadOptions(column_names=names),
            parse_options=pc.ParseOptions(
                quote_char=False, escape_char=False, newlines_in_values=False,
                ignore_empty_lines=False,
            ),
            convert_options=pc.ConvertOptions(
                column_types={n: pa.float64() for n in names},
                null_values=[], strings_can_be_null=False, quoted_strings_can_be_null=False,
                check_utf8=False,
            ),
        )
    except (pa.ArrowException, ValueError):
        return None
    columns = [_float64(table.column(i)) for i in range(ncols)]
    # min and max are NaN if any value is, +-inf if any value is infinite: no mask allocated.
    if not all(np.isfinite(c.min()) and np.isfinite(c.max()) for c in columns):
        return None
    return columns
