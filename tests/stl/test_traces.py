"""Tests for stl.traces: CSV reading (fast and precise paths) and array validation."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from stl.errors import STLError, TraceError
from stl.traces import Trace, read_csv, trace_from_arrays


def _write(tmp_path, text: str, name: str = "trace.csv") -> str:
    path = tmp_path / name
    path.write_bytes(text.encode("utf-8"))
    return str(path)


# --- happy paths -----------------------------------------------------------------------------


def test_reads_time_and_signals(tmp_path):
    path = _write(tmp_path, "time,x,y\n0,1,2\n0.5,3,4\n1.0,-5,6e-1\n")
    tr = read_csv(path)
    assert isinstance(tr, Trace)
    assert tr.source == path
    assert tr.time.dtype == np.float64 and tr.time.tolist() == [0.0, 0.5, 1.0]
    assert tr.names == ("x", "y")
    assert tr.signals["x"].tolist() == [1.0, 3.0, -5.0]
    assert tr.signals["y"].tolist() == [2.0, 4.0, 0.6]
    assert len(tr) == 3 and tr.duration == 1.0


def test_arrays_are_read_only(tmp_path):
    tr = read_csv(_write(tmp_path, "time,x\n0,1\n1,2\n"))
    with pytest.raises(ValueError):
        tr.signals["x"][0] = 5.0
    with pytest.raises(ValueError):
        tr.time[0] = 5.0


def test_time_column_anywhere_and_renamed(tmp_path):
    tr = read_csv(_write(tmp_path, "x,t\n1,0\n2,0.1\n"), time_column="t")
    assert tr.time.tolist() == [0.0, 0.1]
    assert tr.names == ("x",)


def test_dt_without_time_column(tmp_path):
    tr = read_csv(_write(tmp_path, "x,y\n1,2\n3,4\n5,6\n"), dt=0.25)
    assert tr.time.tolist() == [0.0, 0.25, 0.5]
    assert tr.names == ("x", "y")


def test_dt_overrides_time_column(tmp_path):
    # The time column stays out of the signals even though dt gives the timestamps.
    tr = read_csv(_write(tmp_path, "time,x\n5,1\n3,2\n"), dt=2.0)
    assert tr.time.tolist() == [0.0, 2.0]
    assert tr.names == ("x",)


def test_crlf_bom_spaces_quotes_and_blank_lines(tmp_path):
    text = '\ufeff"time", x \r\n0, 1\r\n\r\n1 ,2\r\n\r\n'
    tr = read_csv(_write(tmp_path, text))
    assert tr.time.tolist() == [0.0, 1.0]
    assert tr.signals["x"].tolist() == [1.0, 2.0]


def test_single_column_and_single_row(tmp_path):
    tr = read_csv(_write(tmp_path, "x\n7\n"), dt=1.0)
    assert tr.signals["x"].tolist() == [7.0] and tr.duration == 0.0


def test_stream_and_stdin(tmp_path, monkeypatch):
    tr = read_csv(io.StringIO("time,x\n0,1\n1,2\n"))
    assert tr.source == "<stream>" and tr.signals["x"].tolist() == [1.0, 2.0]

    class _Stdin(io.TextIOWrapper):
        pass

    fake = _Stdin(io.BytesIO(b"time,x\n0,3\n1,4\n"), encoding="utf-8")
    monkeypatch.setattr("sys.stdin", fake)
    tr = read_csv("-")
    assert tr.source == "<stdin>" and tr.signals["x"].tolist() == [3.0, 4.0]


def test_large_file_matches_values(tmp_path):
    rng = np.random.default_rng(0)
    n = 20_000
    t = np.arange(n) * 0.01
    x = rng.normal(size=n)
    path = tmp_path / "big.csv"
    with open(path, "w") as f:
        f.write("time,x\n")
        np.savetxt(f, np.column_stack([t, x]), delimiter=",", fmt="%.17g")
    tr = read_csv(path)
    np.testing.assert_array_equal(tr.time, t)
    np.testing.assert_array_equal(tr.signals["x"], x)


# --- bad CSV input: one test per failure, with message and location --------------------------


def _error(tmp_path, text: str, **kwargs) -> TraceError:
    path = _write(tmp_path, text)
    with pytest.raises(TraceError) as info:
        read_csv(path, **kwargs)
    err = info.value
    assert isinstance(err, STLError)
    assert err.source == path
    assert "\n" not in str(err)
    return err


def test_missing_file(tmp_path):
    path = str(tmp_path / "nope.csv")
    with pytest.raises(TraceError, match="no such trace file") as info:
        read_csv(path)
    assert info.value.source == path and str(info.value).startswith(path + ":")


def test_directory(tmp_path):
    with pytest.raises(TraceError, match="directory"):
        read_csv(tmp_path)


def test_empty_file(tmp_path):
    err = _error(tmp_path, "")
    assert "empty trace file" in err.message and "header" in err.message


def test_whitespace_only_file(tmp_path):
    assert "empty trace file" in _error(tmp_path, "\n  \n").message


def test_header_only(tmp_path):
    err = _error(tmp_path, "time,x\n")
    assert err.message == "no data rows after the header" and err.line == 1


def test_no_header(tmp_path):
    err = _error(tmp_path, "0,1\n1,2\n")
    assert "header" in err.message and "'0,1'" in err.message
    assert err.line == 1


def test_duplicate_column(tmp_path):
    err = _error(tmp_path, "time,x,y,x\n0,1,2,3\n")
    assert err.message == "duplicate column name 'x' (also column 2)"
    assert (err.line, err.column) == (1, 4)
    assert str(err).endswith(":1:4: duplicate column name 'x' (also column 2)")


def test_empty_column_name(tmp_path):
    err = _error(tmp_path, "time,,y\n0,1,2\n")
    assert "column 2 has an empty name" in err.message and (err.line, err.column) == (1, 2)


def test_ragged_row_too_few(tmp_path):
    err = _error(tmp_path, "time,x,y\n0,1,2\n1,2\n2,3,4\n")
    assert err.message == "expected 3 fields, got 2"
    assert err.line == 3 and err.column is None
    assert str(err) == f"{err.source}:3: expected 3 fields, got 2"


def test_ragged_row_too_many(tmp_path):
    err = _error(tmp_path, "time,x\n0,1\n1,2\n2,3,4\n")
    assert err.message == "expected 2 fields, got 3" and err.line == 4


def test_ragged_rows_that_balance_out(tmp_path):
    # Same total number of commas as a well-formed file: the per-row check must catch it.
    err = _error(tmp_path, "time,x,y\n0,1\n1,2,3,4\n")
    assert err.message == "expected 3 fields, got 2" and err.line == 2


def test_ragged_row_after_blank_lines_has_file_line(tmp_path):
    err = _error(tmp_path, "time,x\n0,1\n\n\n1\n")
    assert err.line == 5


def test_non_numeric_value(tmp_path):
    err = _error(tmp_path, "time,x,speed\n0,1,2\n1,2,fast\n")
    assert err.message == "column 'speed': 'fast' is not a number"
    assert (err.line, err.column) == (3, 3)
    assert str(err) == f"{err.source}:3:3: column 'speed': 'fast' is not a number"


def test_empty_value(tmp_path):
    err = _error(tmp_path, "time,x\n0,1\n1,\n")
    assert err.message == "column 'x': empty value" and (err.line, err.column) == (3, 2)


def test_underscore_number_is_rejected(tmp_path):
    err = _error(tmp_path, "time,x\n0,1_000\n")
    assert "'1_000' is not a number" in err.message


@pytest.mark.parametrize("text", ["nan", "NaN", "inf", "-inf", "Infinity"])
def test_non_finite_value(tmp_path, text):
    err = _error(tmp_path, f"time,x\n0,1\n1,2\n2,{text}\n")
    assert err.message == f"column 'x': {text!r} is not a finite number"
    assert (err.line, err.column) == (4, 2)


def test_first_error_in_file_order(tmp_path):
    err = _error(tmp_path, "time,x\n0,nan\n1,2,3\n")
    assert err.line == 2


def test_missing_time_column(tmp_path):
    err = _error(tmp_path, "t,x\n0,1\n")
    assert "no column named 'time'" in err.message
    assert "--time-column" in err.message and "--dt" in err.message
    assert "columns: t, x" in err.message and err.line == 1


@pytest.mark.parametrize("times,line", [([0, 1, 1], 4), ([0, 2, 1], 4), ([1, 2, 3, 0], 5)])
def test_non_increasing_time(tmp_path, times, line):
    rows = "".join(f"{i},{t}\n" for i, t in enumerate(times))
    err = _error(tmp_path, "x,time\n" + rows)
    assert "time must be strictly increasing" in err.message
    assert (err.line, err.column) == (line, 2)


def test_non_increasing_time_after_blank_line(tmp_path):
    err = _error(tmp_path, "time,x\n0,1\n\n0,2\n")
    assert err.line == 4 and "0 follows 0" in err.message


@pytest.mark.parametrize("dt", [0.0, -1.0, math.nan, math.inf])
def test_bad_dt(tmp_path, dt):
    err = _error(tmp_path, "x\n1\n", dt=dt)
    assert "dt must be a positive number" in err.message


# --- arrays ----------------------------------------------------------------------------------


def test_from_arrays_defaults_and_time():
    tr = trace_from_arrays({"x": [1, 2, 3]})
    assert tr.time.tolist() == [0.0, 1.0, 2.0] and tr.source == "<arrays>"
    tr = trace_from_arrays({"x": np.array([1.0, 2.0])}, time=np.array([0.0, 0.3]))
    assert tr.time.tolist() == [0.0, 0.3]


def test_from_arrays_copies():
    x = np.array([1.0, 2.0])
    tr = trace_from_arrays({"x": x}, dt=1.0)
    x[0] = 9.0
    assert tr.signals["x"][0] == 1.0


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"signals": {}}, "at least one signal"),
        ({"signals": {"x": ["a", "b"]}}, "signal 'x': not an array of numbers"),
        ({"signals": {"x": [[1.0, 2.0]]}}, r"signal 'x': expected shape \[T\], got \[1, 2\]"),
        ({"signals": {"x": []}}, "signal 'x': no samples"),
        ({"signals": {"x": [1.0], "y": [1.0, 2.0]}}, "same length, got x: 1, y: 2"),
        ({"signals": {"x": [1.0, math.inf]}}, "signal 'x': sample 1 is inf"),
        ({"signals": {"x": [1.0, 2.0]}, "time": [0.0]}, "time has 1 samples"),
        ({"signals": {"x": [1.0, 2.0]}, "time": [0.0, math.nan]}, "time: sample 1 is nan"),
        ({"signals": {"x": [1, 2, 3]}, "time": [0.0, 1.0, 1.0]}, r"time\[2\] = 1 follows"),
        ({"signals": {"x": [1.0]}, "time": [0.0], "dt": 1.0}, "not both"),
        ({"signals": {"x": [1.0]}, "dt": -1.0}, "dt must be a positive number"),
    ],
)
def test_from_arrays_errors(kwargs, match):
    with pytest.raises(TraceError, match=match):
        trace_from_arrays(**kwargs)
