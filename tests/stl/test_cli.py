"""Tests for the ``stl`` command line: exit status, table, JSON, files written, errors."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stl.cli import main
from stl.traces import read_csv

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _csv(tmp_path, text: str, name: str = "trace.csv") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


@pytest.fixture
def trace(tmp_path) -> str:
    """x rises 1, 2, 5 at t = 0, 1, 2; y is constant."""
    return _csv(tmp_path, "time,x,y\n0,1,0\n1,2,0\n2,5,0\n")


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return status, out, err


def _fails(capsys, *argv: str) -> list[str]:
    """Run a command that must fail with status 2; return its stderr lines."""
    status, out, err = _run(capsys, *argv)
    assert status == 2, err
    assert out == ""
    lines = err.rstrip("\n").splitlines()
    assert any(line.startswith("stl: error: ") for line in lines), err
    return lines


# --- verdicts and the table ------------------------------------------------------------------


def test_satisfied_inline_formula(capsys, trace):
    status, out, err = _run(capsys, "check", "G(x <= 6)", trace)
    assert status == 0 and err == ""
    lines = out.splitlines()
    assert lines[0] == f"{trace}: 3 samples, t = 0 .. 2"
    header = next(line for line in lines if line.startswith("requirement"))
    assert header.split() == ["requirement", "robustness", "verdict", "first", "violation", "formula"]
    row = next(line for line in lines if line.startswith("phi"))
    assert row.split()[:4] == ["phi", "1", "satisfied", "-"]
    assert row.endswith("G(x <= 6)")
    assert lines[-1] == "SATISFIED: all 1 requirement(s) hold"
    assert "\x1b[" not in out  # not a terminal: no colour


def test_violated_inline_formula(capsys, trace):
    status, out, _ = _run(capsys, "check", "G(x <= 3)", trace)
    assert status == 1
    row = next(line for line in out.splitlines() if line.startswith("phi"))
    assert row.split()[:5] == ["phi", "-2", "violated", "t", "="]
    assert "t = 0" in row
    assert out.splitlines()[-1] == "VIOLATED: 1 of 1 requirement(s) fail (phi)"


def test_satisfied_at_start_but_violated_later(capsys, trace):
    # No G: the verdict is rho[0] >= 0, the first violation is the first sample with rho < 0.
    status, out, _ = _run(capsys, "check", "x <= 3", trace)
    assert status == 0
    row = next(line for line in out.splitlines() if line.startswith("phi"))
    assert row.split()[:3] == ["phi", "2", "satisfied"] and "t = 2" in row


def test_table_columns_are_aligned(capsys, tmp_path):
    spec = tmp_path / "s.stl"
    spec.write_text("require a_long_name: G(x <= 6)\nrequire b: G(x <= 3)\n")
    path = _csv(tmp_path, "time,x\n0,1\n1,2\n2,5\n")
    status, out, _ = _run(capsys, "check", str(spec), path)
    assert status == 1
    lines = out.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("requirement"))
    header, rule, row_a, row_b = lines[i:i + 4]
    col = header.index("verdict")
    assert row_a.index("satisfied") == col and row_b.index("violated") == col
    assert rule[col - 2:col] == "  " and rule[col] == "-"
    assert row_a[col - 3:col] == "1  " and row_b[col - 4:col] == "-2  "  # numbers right-aligned
    assert lines[-1] == "VIOLATED: 1 of 2 requirement(s) fail (b)"


def test_colour_only_on_a_terminal(monkeypatch, capsys, trace):
    class _Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    fake = _Tty()
    monkeypatch.setattr(sys, "stdout", fake)
    monkeypatch.delenv("NO_COLOR", raising=False)
    assert main(["check", "G(x <= 3)", trace]) == 1
    assert "\x1b[31mviolated" in fake.getvalue()


# --- JSON ------------------------------------------------------------------------------------


def test_json_schema(capsys, trace):
    status, out, _ = _run(capsys, "check", "G(x <= 3)", trace, "--json")
    assert status == 1
    report = json.loads(out)  # exactly one JSON document
    assert report == {
        "satisfied": False,
        "requirements": [{
            "name": "phi",
            "formula": "G(x <= 3)",
            "robustness": -2.0,
            "satisfied": False,
            "weight": 1.0,
            "first_violation": 0.0,
        }],
    }


def test_json_infinities_are_strings_and_no_violation_is_null(capsys, trace):
    status, out, _ = _run(capsys, "check", "true", trace, "--json")
    req = json.loads(out)["requirements"][0]
    assert status == 0 and req["robustness"] == "inf" and req["first_violation"] is None
    status, out, _ = _run(capsys, "check", "false", trace, "--json")
    req = json.loads(out)["requirements"][0]
    assert status == 1 and req["robustness"] == "-inf" and req["first_violation"] == 0.0
    assert "NaN" not in out and "Infinity" not in out


def test_json_for_a_spec_with_weights(capsys):
    status, out, _ = _run(
        capsys, "check", str(EXAMPLES / "platoon.stl"), str(EXAMPLES / "platoon_violation.csv"), "--json"
    )
    assert status == 1
    report = json.loads(out)
    assert report["satisfied"] is False
    reqs = {r["name"]: r for r in report["requirements"]}
    assert reqs["distance"]["weight"] == 0.98 and reqs["distance"]["satisfied"] is False
    assert isinstance(reqs["distance"]["first_violation"], float)
    assert set(reqs["distance"]) == {"name", "formula", "robustness", "satisfied", "weight", "first_violation"}


# --- examples --------------------------------------------------------------------------------


def test_example_trace_satisfies_the_example_spec(capsys):
    status, out, err = _run(capsys, "check", str(EXAMPLES / "platoon.stl"), str(EXAMPLES / "platoon_trace.csv"))
    assert status == 0, out + err
    assert err == ""  # the spec's horizon fits the 10 s trace: no warning
    assert "distance" in out and "tracking" in out


def test_example_violation(capsys):
    status, out, _ = _run(capsys, "check", str(EXAMPLES / "distance.stl"), str(EXAMPLES / "platoon_violation.csv"))
    assert status == 1 and "violated" in out


# --- options ---------------------------------------------------------------------------------


def test_param_overrides_inline(capsys, trace):
    assert _run(capsys, "check", "G(x <= c)", trace, "-p", "c=10")[0] == 0
    assert _run(capsys, "check", "G(x <= c)", trace, "-p", "c=4")[0] == 1


def test_param_overrides_spec(capsys, tmp_path):
    spec = tmp_path / "s.stl"
    spec.write_text("param c = 10\nrequire small: G(x <= c)\n")
    path = _csv(tmp_path, "time,x\n0,1\n1,5\n")
    assert _run(capsys, "check", str(spec), path)[0] == 0
    status, out, _ = _run(capsys, "check", str(spec), path, "--param", "c=4", "--json")
    assert status == 1 and json.loads(out)["requirements"][0]["robustness"] == -1.0


def test_dt_and_time_column(capsys, tmp_path):
    path = _csv(tmp_path, "x\n1\n2\n5\n")
    status, out, _ = _run(capsys, "check", "x <= 3", path, "--dt", "0.5", "--json")
    assert status == 0 and json.loads(out)["requirements"][0]["first_violation"] == 1.0
    path = _csv(tmp_path, "t,x\n0,1\n3,2\n7,5\n", name="t.csv")
    status, out, _ = _run(capsys, "check", "x <= 3", path, "--time-column", "t", "--json")
    assert status == 0 and json.loads(out)["requirements"][0]["first_violation"] == 7.0


def test_stdin(capsys, monkeypatch):
    fake = io.TextIOWrapper(io.BytesIO(b"time,x\n0,1\n1,2\n"), encoding="utf-8")
    monkeypatch.setattr(sys, "stdin", fake)
    status, out, _ = _run(capsys, "check", "G(x < 3)", "-")
    assert status == 0 and out.startswith("<stdin>: 2 samples")


def test_output_csv(capsys, tmp_path, trace):
    spec = tmp_path / "s.stl"
    spec.write_text("require low: x <= 3\nrequire high: x >= 1.5\n")
    out_path = tmp_path / "rho.csv"
    status, _, _ = _run(capsys, "check", str(spec), trace, "--output", str(out_path))
    assert status == 1
    assert out_path.read_text().splitlines()[0] == "time,low,high"
    rho = read_csv(out_path)
    assert rho.time.tolist() == [0.0, 1.0, 2.0]
    assert rho.signals["low"].tolist() == [2.0, 1.0, -2.0]
    assert rho.signals["high"].tolist() == [-0.5, 0.5, 3.5]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rho.csv", "s.stl", "trace.csv"]  # no temp files


def test_output_to_missing_directory(capsys, tmp_path, trace):
    lines = _fails(capsys, "check", "x <= 3", trace, "--output", str(tmp_path / "no" / "rho.csv"))
    assert "No such file or directory" in lines[0]
    assert not (tmp_path / "no").exists()


def test_plot_png(capsys, tmp_path, trace):
    png = tmp_path / "plot.png"
    status, _, _ = _run(capsys, "check", "G(x <= 3) & y < 1", trace, "--plot", str(png))
    assert status == 1
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plot.png", "trace.csv"]


def test_plot_with_units_and_a_spec(capsys, tmp_path):
    png = tmp_path / "platoon.png"
    status, _, _ = _run(
        capsys, "check", str(EXAMPLES / "platoon.stl"), str(EXAMPLES / "platoon_violation.csv"),
        "--plot", str(png), "--unit", "d=m", "--unit", "time=s",
    )
    assert status == 1 and png.read_bytes()[:4] == b"\x89PNG"


def test_bad_unit_syntax(capsys, trace):
    lines = _fails(capsys, "check", "x <= 3", trace, "--plot", "p.png", "--unit", "d")
    assert lines[-1] == "stl: error: --unit expects NAME=UNIT (e.g. --unit d=m), got 'd'"


def test_thousand_row_trace(capsys, tmp_path):
    t = np.arange(1000) * 0.01
    x = 2.0 * np.sin(t)
    path = tmp_path / "long.csv"
    with open(path, "w") as f:
        f.write("time,x\n")
        np.savetxt(f, np.column_stack([t, x]), delimiter=",", fmt="%.10g")
    status, out, err = _run(capsys, "check", "G[0,5](x <= 3 & x >= -3)", str(path), "--json")
    assert status == 0 and err == ""
    rho = json.loads(out)["requirements"][0]["robustness"]
    window = x[t <= 5.0 + 1e-9]
    assert rho == pytest.approx(min(3.0 - window.max(), window.min() + 3.0), abs=1e-9)


def test_short_trace_warning(capsys, trace):
    status, _, err = _run(capsys, "check", "G[0,100](x <= 6)", trace)
    assert status == 0  # the warning does not change the verdict
    assert err.startswith("stl: warning: requirement 'phi' looks 100 time units ahead")
    assert "lasts 2" in err


def test_no_warning_for_unbounded_or_fitting_horizon(capsys, trace):
    assert _run(capsys, "check", "G(x <= 6) & F[0,2](x > 4)", trace)[2] == ""


# --- bad input: exit 2, one message, no traceback --------------------------------------------


def test_malformed_formula(capsys, trace):
    lines = _fails(capsys, "check", "G[0,1](x <= )", trace)
    assert lines[0].startswith("stl: error: <formula>:1:")
    assert lines[1] == "G[0,1](x <= )"
    assert lines[2].strip() == "^"
    col = int(lines[0].split(":")[4])
    assert lines[2].index("^") == col - 1


def test_malformed_spec(capsys, tmp_path, trace):
    spec = tmp_path / "bad.stl"
    spec.write_text("param c = 1\nrequire r: G(x <= c\n")
    lines = _fails(capsys, "check", str(spec), trace)
    assert lines[0].startswith(f"stl: error: {spec}:")


def test_missing_spec_file(capsys, trace):
    lines = _fails(capsys, "check", "nope/missing.stl", trace)
    assert lines[0] == "stl: error: nope/missing.stl: no such spec file"


def test_unknown_signal_has_caret(capsys, trace):
    lines = _fails(capsys, "check", "G(x <= 3 & zz > 0)", trace)
    assert "zz" in lines[0] and lines[0].startswith("stl: error: <formula>:1:12:")
    assert lines[1] == "G(x <= 3 & zz > 0)"
    assert lines[2] == " " * 11 + "^"


def test_unknown_signal_in_a_spec_points_into_the_file(capsys, tmp_path, trace):
    spec = tmp_path / "s.stl"
    spec.write_text("param c = 1\nrequire r: G(x <= c)\nrequire q: F(speed > c)\n")
    lines = _fails(capsys, "check", str(spec), trace)
    assert lines[0].startswith(f"stl: error: {spec}:3:14: unknown signal 'speed'")
    assert lines[1:] == ["require q: F(speed > c)", " " * 13 + "^"]


def test_unknown_signal_that_may_be_a_parameter(capsys, trace):
    lines = _fails(capsys, "check", "G(x <= c)", trace)
    assert "-p c=VALUE" in lines[0]


def test_unknown_param_inline(capsys, trace):
    lines = _fails(capsys, "check", "G(x <= cmax)", trace, "-p", "cmx=3")
    assert "unknown parameter 'cmx'" in lines[0] and "did you mean 'cmax'" in lines[0]


def test_unknown_param_spec(capsys, tmp_path, trace):
    spec = tmp_path / "s.stl"
    spec.write_text("param dmax = 10\nrequire r: G(x <= dmax)\n")
    lines = _fails(capsys, "check", str(spec), trace, "-p", "dmx=3")
    assert "dmx" in lines[-1] or "dmx" in lines[0]


@pytest.mark.parametrize(
    "item,message",
    [
        ("c", "-p expects NAME=VALUE (e.g. -p dmax=10), got 'c'"),
        ("=3", "-p expects NAME=VALUE (e.g. -p dmax=10), got '=3'"),
        ("1c=3", "-p expects NAME=VALUE (e.g. -p dmax=10), got '1c=3'"),
        ("c=abc", "-p c: expected a number, got 'abc'"),
        ("c=nan", "-p c: expected a number, got 'nan'"),
    ],
)
def test_bad_param_syntax(capsys, trace, item, message):
    lines = _fails(capsys, "check", "G(x <= c)", trace, "-p", item)
    assert lines[-1] == f"stl: error: {message}"
    assert lines[0].startswith("usage: stl")


@pytest.mark.parametrize(
    "text,expected",
    [
        ("time,x\n0,1\n1,2,3\n", ":3: expected 2 fields, got 3"),
        ("time,x\n0,1\n1,fast\n", ":3:2: column 'x': 'fast' is not a number"),
        ("time,x\n0,1\n1,nan\n", ":3:2: column 'x': 'nan' is not a finite number"),
        ("time,x\n0,1\n1,-inf\n", ":3:2: column 'x': '-inf' is not a finite number"),
        ("time,x\n0,1\n0,2\n", ":3:1: column 'time': time must be strictly increasing, but 0 follows 0"),
        ("time,x,x\n0,1,2\n", ":1:3: duplicate column name 'x' (also column 2)"),
        ("", ": empty trace file: expected a header row naming the columns (e.g. 'time,x')"),
        ("time,x\n", ":1: no data rows after the header"),
    ],
)
def test_bad_trace(capsys, tmp_path, text, expected):
    path = _csv(tmp_path, text)
    lines = _fails(capsys, "check", "G(x <= 3)", path)
    assert lines == [f"stl: error: {path}{expected}"]


def test_missing_time_column(capsys, tmp_path):
    path = _csv(tmp_path, "t,x\n0,1\n")
    lines = _fails(capsys, "check", "G(x <= 3)", path)
    assert lines[0].startswith(f"stl: error: {path}:1: no column named 'time'")
    assert "--time-column" in lines[0] and "--dt" in lines[0]


def test_missing_trace(capsys, tmp_path):
    path = str(tmp_path / "missing.csv")
    assert _fails(capsys, "check", "G(x <= 3)", path) == [f"stl: error: {path}: no such trace file"]


@pytest.mark.parametrize(
    "argv",
    [[], ["check"], ["check", "G(x < 1)"], ["frobnicate"], ["check", "x<1", "t.csv", "--dt", "-1"],
     ["check", "x<1", "t.csv", "--dt", "zero"], ["check", "x<1", "t.csv", "--bogus"]],
)
def test_usage_errors_exit_2(capsys, argv):
    status, out, err = _run(capsys, *argv)
    assert status == 2 and "usage: stl" in err


def test_help_exits_0(capsys):
    status, out, _ = _run(capsys, "check", "--help")
    assert status == 0 and "--time-column" in out


def test_keyboard_interrupt(capsys, monkeypatch, trace):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("stl.traces.read_csv", interrupted)
    status, _, err = _run(capsys, "check", "G(x <= 3)", trace)
    assert status == 130 and err == "stl: interrupted\n"


# --- other subcommands -----------------------------------------------------------------------


def test_print_formula(capsys):
    status, out, _ = _run(capsys, "print", "G[0,5](x<=c&y>0)", "-p", "c=2")
    assert status == 0 and out == "G[0, 5](x <= 2 & y > 0)\n"


def test_print_and_signals_of_a_spec(capsys):
    status, out, _ = _run(capsys, "print", str(EXAMPLES / "platoon.stl"))
    assert status == 0 and [line.split(":")[0] for line in out.splitlines()] == ["distance", "tracking"]
    status, out, _ = _run(capsys, "signals", str(EXAMPLES / "platoon.stl"))
    assert status == 0 and out.split() == ["d", "v_f", "v_l"]


def test_print_malformed(capsys):
    assert _fails(capsys, "print", "x <")[0].startswith("stl: error: <formula>:1:")


# --- start-up: no torch ----------------------------------------------------------------------


def test_cli_does_not_import_torch(trace):
    code = (
        "import sys\n"
        "import stl.cli\n"
        "assert 'torch' not in sys.modules, 'import stl.cli imported torch'\n"
        "status = stl.cli.main(['check', 'G(x <= 6)', sys.argv[1], '--json'])\n"
        "assert status == 0, status\n"
        "assert 'torch' not in sys.modules, 'stl check imported torch'\n"
        "assert 'matplotlib' not in sys.modules, 'stl check imported matplotlib without --plot'\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONSTARTUP"}
    proc = subprocess.run([sys.executable, "-c", code, trace], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
