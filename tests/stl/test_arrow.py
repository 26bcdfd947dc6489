"""Parquet and Feather traces, and pyarrow's CSV fast path (results and errors as NumPy's)."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from stl import _arrow
from stl.cli import main
from stl.errors import TraceError
from stl.traces import read_csv, read_trace

pa = pytest.importorskip("pyarrow")  # the [arrow] extra; the test extra installs it
import pyarrow.feather as pf  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402


def _table(path, columns: dict, fmt: str) -> str:
    table = pa.table(columns)
    if fmt == "parquet":
        pq.write_table(table, path)
    else:
        pf.write_feather(table, path)
    return str(path)


@pytest.fixture(params=["parquet", "feather"])
def fmt(request):
    return request.param


# --- Parquet and Feather ---------------------------------------------------------------------


def test_columnar_equals_csv(tmp_path, fmt):
    rng = np.random.default_rng(0)
    time = np.cumsum(rng.uniform(0.1, 1.0, 50))
    x, k = rng.normal(size=50), rng.integers(-5, 5, 50)
    path = _table(tmp_path / f"t.{fmt}", {"x": x, "time": time, "k": k}, fmt)
    csv = tmp_path / "t.csv"
    csv.write_text("x,time,k\n" + "".join(f"{float(a)!r},{float(t)!r},{int(b)}\n" for a, t, b in zip(x, time, k)))
    got, want = read_trace(path), read_csv(csv)
    assert got.names == want.names == ("x", "k") and got.source == path
    np.testing.assert_array_equal(got.time, want.time)
    for name in want.names:
        np.testing.assert_array_equal(got.signals[name], want.signals[name])
    with pytest.raises(ValueError):
        got.signals["x"][0] = 1.0  # read-only, like a CSV trace
    assert read_trace(path, dt=0.5).time.tolist()[:3] == [0.0, 0.5, 1.0]


def test_format_flag_overrides_extension(tmp_path, fmt):
    path = _table(tmp_path / "log.bin", {"time": [0.0, 1.0], "x": [1.0, 2.0]}, fmt)
    assert read_trace(path, format=fmt).signals["x"].tolist() == [1.0, 2.0]
    with pytest.raises(TraceError, match="no data rows|header|not a number|columns"):
        read_trace(path)  # taken for a CSV


@pytest.mark.parametrize(
    "columns, match",
    [
        ({"time": [0.0, 1.0], "x": [1.0, None]}, r"row 2, column 'x' \(column 2\): empty value"),
        ({"time": [0.0, 1.0], "x": ["a", "b"]}, r"column 'x' \(column 2\) holds string, not numbers"),
        ({"time": [0.0, 1.0], "x": [1.0, float("nan")]}, r"row 2, column 'x' \(column 2\): nan is not a finite"),
        ({"time": [0.0, 2.0, 1.0], "x": [1.0, 2.0, 3.0]}, r"row 3, column 'time': time must be strictly increasing, but 1 follows 2"),
        ({"t": [0.0, 1.0], "x": [1.0, 2.0]}, r"no column named 'time' \(columns: t, x\)"),
        ({"time": pa.array([], pa.float64()), "x": pa.array([], pa.float64())}, "no data rows"),
        ({"time": [0.0, 1.0], "": [1.0, 2.0]}, "column 2 has an empty name"),
    ],
)
def test_columnar_errors(tmp_path, fmt, columns, match):
    path = _table(tmp_path / f"t.{fmt}", columns, fmt)
    with pytest.raises(TraceError, match=match) as info:
        read_trace(path)
    assert str(info.value).startswith(path + ":")


def test_unreadable_and_missing_files(tmp_path, fmt):
    bad = tmp_path / f"t.{fmt}"
    bad.write_bytes(b"time,x\n0,1\n")
    with pytest.raises(TraceError, match=r"not a readable (Parquet|Feather \(Arrow IPC\)) file"):
        read_trace(bad)
    with pytest.raises(TraceError, match="no such trace file"):
        read_trace(tmp_path / f"missing.{fmt}")
    with pytest.raises(TraceError, match="unknown trace format 'xlsx'"):
        read_trace(bad, format="xlsx")


def test_missing_pyarrow_names_the_extra(tmp_path, fmt, monkeypatch):
    path = _table(tmp_path / f"t.{fmt}", {"time": [0.0], "x": [1.0]}, fmt)
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow now fails
    with pytest.raises(TraceError, match=r"needs pyarrow: pip install 'stl-adversarial\[arrow\]'"):
        read_trace(path)


def test_cli_reads_columnar(tmp_path, fmt, capsys):
    path = _table(tmp_path / f"t.{fmt}", {"time": [0.0, 1.0, 2.0], "x": [1.0, 2.0, 5.0]}, fmt)
    assert main(["check", "G(x <= 3)", path]) == 1
    assert main(["check", "G(x <= 6)", path, "--format", fmt]) == 0
    capsys.readouterr()
    assert main(["check", "G(x <= 6)", path, "--format", "csv"]) == 2
    assert "error" in capsys.readouterr().err


# --- CSV through pyarrow -----------------------------------------------------------------------


@pytest.fixture
def arrow_csv(monkeypatch):
    """Read every CSV body through pyarrow, however small."""
    monkeypatch.setattr(_arrow, "CSV_MIN_BYTES", 0)


def _numpy_only(monkeypatch):
    monkeypatch.setattr(_arrow, "available", lambda: False)


def test_arrow_csv_values_identical(tmp_path, monkeypatch):
    rng = np.random.default_rng(1)
    values = np.concatenate([rng.normal(size=300) * 10.0 ** rng.integers(-300, 300, 300),
                             np.round(rng.normal(size=300), 3), [0.1, -0.0, 5e-324, 1.7976931348623157e308]])
    lines = "".join(f"{i},{float(v)!r},{v:.6g}\n" for i, v in enumerate(values))
    path = tmp_path / "t.csv"
    path.write_text("time,x,y\n" + lines)
    monkeypatch.setattr(_arrow, "CSV_MIN_BYTES", 0)
    calls = []
    real = _arrow.csv_columns
    monkeypatch.setattr(_arrow, "csv_columns", lambda *a: calls.append(1) or real(*a))
    fast = read_csv(path)
    assert calls and real(path.read_bytes()[len("time,x,y\n"):].rstrip(), 3) is not None
    _numpy_only(monkeypatch)
    slow = read_csv(path)
    for name in ("x", "y"):
        np.testing.assert_array_equal(fast.signals[name], slow.signals[name])
    np.testing.assert_array_equal(fast.time, slow.time)


BAD_BODIES = [
    "0,1\n1,oops\n", "0,1\n1,\n", "0,1\n1, \n", "0,1\n1,1_0\n", "0,1\n1,nan\n", "0,1\n1,inf\n",
    "0,1\n1,1e999\n", "0,1\n1,2,3\n", "0,1\n1\n", "0,1\n\n1,2\n", "0,1\n1,\"2\"\n", "0,1\n0,2\n",
    "0,1\n1,\u0661\n", "0,1\n1,0x10\n", "0,1\n1,1.5e\n", "0,1\n1,2\n  \n", "0,1\n1,--2\n",
    "0,1\n1,\t\n", "0,1\n1,\"2,5\"\n", "0,1\n  ,2\n",
]


@pytest.mark.parametrize("body", BAD_BODIES)
def test_arrow_csv_errors_identical(tmp_path, monkeypatch, body):
    path = tmp_path / "t.csv"
    path.write_bytes(("time,x\n" + body).encode("utf-8"))

    def outcome():
        try:
            tr = read_csv(path)
        except TraceError as exc:
            return str(exc)
        return (tr.time.tolist(), tr.signals["x"].tolist())

    monkeypatch.setattr(_arrow, "CSV_MIN_BYTES", 0)
    with_arrow = outcome()
    _numpy_only(monkeypatch)
    assert with_arrow == outcome()
