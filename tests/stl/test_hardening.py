"""Regression tests for the hardening of ``stl`` (issue 14): one test per item found by fuzzing.

Every command-line test checks the exit status, that stderr is one line (or the documented
lines) and that no traceback escapes; every value test checks the value against an independent
truth (the brute-force reference evaluator, or the mathematics by hand).
"""

from __future__ import annotations

import math
import os
import stat

import numpy as np
import pytest
import torch

from stl import parse, parse_spec
from stl import syntax as S
from stl.backends import numpy as numpy_backend
from stl.cli import main
from stl.errors import STLError, STLSyntaxError, TraceError
from stl.traces import read_csv

from . import reference
from .test_cli import _csv


@pytest.fixture
def trace(tmp_path) -> str:
    return _csv(tmp_path, "time,x\n0,1\n1,2\n2,3\n")


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def _error(capsys, *argv: str, status: int = 2) -> str:
    """The one message line of a command that must fail with ``status``.

    Around it stderr may hold only argparse's usage line (before) or the offending line of a
    formula with its caret (after).
    """
    got, out, err = _run(capsys, *argv)
    assert got == status, err
    assert "Traceback" not in err
    lines = [ln for ln in err.strip("\n").splitlines() if ln.startswith(("stl: ", "stl check: "))]
    assert len(lines) == 1, err
    return lines[0]


# --- a crash must never look like a verdict ------------------------------------------------


def _inject_fault(monkeypatch):
    """Make the NumPy backend's ``G`` rule crash, as a bug would."""
    faulty = numpy_backend.RULES.derive("faulty NumPy backend")

    @faulty.rule(S.Always)
    def _(ctx, node, x):
        raise ZeroDivisionError("injected fault")

    monkeypatch.setattr(numpy_backend, "RULES", faulty)


def test_an_internal_error_exits_3_with_one_line_naming_the_inputs(capsys, monkeypatch, trace):
    monkeypatch.delenv("STL_ADVERSARIAL_DEBUG", raising=False)
    _inject_fault(monkeypatch)
    line = _error(capsys, "check", "G(x > 0)", trace, status=3)
    assert line.startswith(f"stl: internal error on G(x > 0), {trace}: ZeroDivisionError: injected fault")
    assert "--debug" in line


@pytest.mark.parametrize("how", ["flag", "env"])
def test_debug_shows_the_traceback(capsys, monkeypatch, trace, how):
    _inject_fault(monkeypatch)
    argv = ["check", "G(x > 0)", trace]
    if how == "flag":
        monkeypatch.delenv("STL_ADVERSARIAL_DEBUG", raising=False)
        argv.append("--debug")
    else:
        monkeypatch.setenv("STL_ADVERSARIAL_DEBUG", "1")
    status, _, err = _run(capsys, *argv)
    assert status == 3
    assert "Traceback (most recent call last)" in err and "injected fault" in err


def test_a_violation_is_still_1_and_bad_input_2(capsys, trace):
    assert _run(capsys, "check", "G(x > 2)", trace)[0] == 1
    assert _run(capsys, "check", "G(x >", trace)[0] == 2


# --- the formula language -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("op", "n"),
    [("&", 1500), ("|", 1500), ("->", 1500), pytest.param("&", 30000, marks=pytest.mark.slow)],
)
def test_flat_chains_of_any_length_parse_print_and_evaluate(op, n):
    # 1,500 is past the 1,000 frames of Python's default recursion limit.
    text = f" {op} ".join(f"x > {i % 7}" for i in range(n))
    phi = parse(text)
    assert phi.nesting == 2  # a chain is one level, its comparisons the second
    assert parse(str(phi)) == phi
    assert phi.horizon == 0.0
    x = np.array([3.0, 8.0])
    rho = phi.robustness({"x": x})
    if op == "&":
        expected = x - 6
    elif op == "|":
        expected = x - 0
    else:  # right-associative: a -> (b -> (... -> z)), robustness max(-a, -b, ..., z)
        expected = np.maximum(np.max([-(x - i % 7) for i in range(n - 1)], axis=0), x - (n - 1) % 7)
    np.testing.assert_array_equal(rho, expected)
    np.testing.assert_array_equal(phi.robustness({"x": torch.tensor(x)}).numpy(), expected)


def test_long_arithmetic_and_parameter_chains():
    assert parse("x" + " + 1" * 5000 + " > 0").robustness({"x": np.zeros(2)}).tolist() == [5000.0] * 2
    spec = parse_spec("param p = " + " + ".join(["0.5"] * 5000) + "\nrequire r: G[0, p](x > 0)")
    assert spec.params["p"] == 2500.0


@pytest.mark.parametrize(
    ("template", "depth"),
    [("G[0,1]({})", S.MAX_NESTING), ("!({})", 1000), ("F[0,0.5] {}", 1000),
     ("(x > 0) U[0,1] ({})", 1000), ("H[0,1]({})", 1000), ("O ({})", 1000)],
)
def test_deep_nesting_works_everywhere(template, depth):
    text = "x > 0"
    for _ in range(depth - 1):
        text = template.format(text)
    phi = parse(text)
    assert phi.nesting == depth
    assert parse(str(phi)) == phi and hash(parse(str(phi))) == hash(phi)
    assert math.isfinite(phi.horizon)
    x = np.array([-1.0, 0.5, 2.0, 1.0])
    rho = phi.robustness({"x": x}, dt=1.0)
    xt = torch.tensor(x, requires_grad=True)
    rho_t = phi.robustness({"x": xt}, dt=1.0)
    rho_t.sum().backward()
    np.testing.assert_array_equal(rho_t.detach().numpy(), rho)
    spec = parse_spec(f"require deep: {text}")
    assert spec["deep"].formula == phi
    # The two backends agree with each other; the reference (recursive, small depths only) is
    # checked against them in the fuzz tests.


def test_deeper_nesting_is_a_clear_error():
    text = "G[0,1]" * S.MAX_NESTING + "(x > 0)"
    with pytest.raises(STLSyntaxError, match="nested too deeply: 2001 levels, at most 2000"):
        parse(text)
    with pytest.raises(STLSyntaxError, match="nested too deeply"):
        parse_spec(f"require r: {text}")


def test_deep_nesting_from_the_command_line(capsys, trace):
    text = "!" * 1500 + "(x > 0)"  # an even number of negations
    assert _run(capsys, "check", text, trace)[0] == 0
    line = _error(capsys, "print", "(" * 3000 + "!" * 2500 + "x > 0" + ")" * 3000)
    assert "nested too deeply" in line


@pytest.mark.parametrize(
    ("formula", "expected"),
    [
        # A window longer than the trace is clipped to it.
        ("G[0,1e308](x > 0)", [1.0, 2.0, 3.0]),
        ("F[1e308,inf](x > 0)", [-math.inf] * 3),  # starts after the trace: empty
        ("F[1e300,1e308](x > 0)", [-math.inf] * 3),
        ("(x > 2) U[0,1e308] (x > 2.5)", [-1.0, 0.0, 0.5]),
        ("H[0,1e308](x > 0)", [1.0, 1.0, 1.0]),
        ("O[1e308,inf](x > 0)", [-math.inf] * 3),
        ("(x > 0) S[1e300,1e308] (x > 1)", [-math.inf] * 3),
    ],
)
def test_huge_intervals_are_clipped(formula, expected):
    phi = parse(formula)
    signals, time = {"x": [1.0, 2.0, 3.0]}, np.array([0.0, 1.0, 2.0])
    assert reference.robustness(phi, signals, time) == expected
    np.testing.assert_array_equal(phi.robustness(signals, time), expected)
    np.testing.assert_array_equal(phi.robustness(signals, dt=1.0), expected)
    np.testing.assert_array_equal(phi.robustness({"x": torch.tensor(signals["x"])}, dt=1.0), expected)


@pytest.mark.parametrize("dt", [1e-320, 5e-324, 1e300])
@pytest.mark.parametrize("formula", ["G[1,2](x > 0)", "G[0,1e308](x > 0)", "(x > 1) U[1,1e308] (x > 2)",
                                     "H[1e-320,1e308](x > 2)", "F[0,5e-324](x > 2)"])
def test_extreme_sampling_periods(formula, dt):
    phi = parse(formula)
    x = [1.0, 2.0, 3.0]
    time = np.arange(3) * dt
    expected = reference.robustness(phi, {"x": x}, time)
    np.testing.assert_array_equal(phi.robustness({"x": x}, dt=dt), expected)
    np.testing.assert_array_equal(phi.robustness({"x": torch.tensor(x)}, dt=dt), expected)


def test_dt_or_time_stamps_beyond_the_float_range_are_clear_errors(capsys, tmp_path, trace):
    line = _error(capsys, "check", "G[0,1](x > 0)", trace, "--dt", "1e308")
    assert "beyond the largest float" in line
    big = _csv(tmp_path, "time,x\n-1e308,1\n0,2\n1e308,3\n", "big.csv")
    assert "span more than the largest float" in _error(capsys, "check", "G[0,1](x > 0)", big)
    with pytest.raises(TraceError, match="beyond the largest float"):
        parse("x > 0").robustness({"x": [1.0, 2.0, 3.0]}, dt=1e308)
    # Stamps near the float range but with a finite span are fine, and windows clip.
    phi = parse("G[0,1e308](x > 0)")
    time = np.array([0.0, 5e307, 1e308])
    assert phi.robustness({"x": [1.0, 2.0, 3.0]}, time).tolist() == [1.0, 2.0, 3.0]
    assert _run(capsys, "check", "x > 0", "--dt", "1e-320", trace)[0] == 0


@pytest.mark.parametrize("name", ["G", "F", "U", "always", "inf", "true", "require"])
def test_parameters_named_like_keywords_are_refused(capsys, trace, name):
    line = _error(capsys, "check", "G(x > 0)", trace, "-p", f"{name}=1")
    assert "reserved keyword" in line
    with pytest.raises(STLError, match="reserved keyword"):
        parse("x > 0", params={name: 1.0})


def test_one_shape_rule_for_signal_free_formulas():
    for formula in ("G(true)", "F[0,1](false)", "true U false"):
        phi = parse(formula)
        assert phi.robustness({"x": np.zeros((2, 5))}, dt=1.0).shape == (2, 5)
        assert tuple(phi.robustness({"x": torch.zeros(2, 5)}, dt=1.0).shape) == (2, 5)
        assert phi.robustness({"x": np.zeros(5), "y": np.zeros((3, 1, 5))}).shape == (3, 1, 5)
        assert tuple(phi.robustness({"x": torch.zeros(5), "y": torch.zeros(3, 1, 5)}).shape) == (3, 1, 5)
        assert phi.robustness({}, time=[0.0, 1.0, 2.0]).shape == (3,)


def test_unicode_digits_are_refused_in_formulas_and_parameters(capsys, trace):
    for text in ("x > ١", "x > １", "G[0,２](x > 0)"):
        with pytest.raises(STLSyntaxError, match="unexpected character"):
            parse(text)
    assert "expected a number" in _error(capsys, "check", "x > c", trace, "-p", "c=１")
    assert "positive number" in _error(capsys, "check", "x > 0", trace, "--dt", "١")


# --- traces ------------------------------------------------------------------------------


@pytest.mark.parametrize("blank", [" ", "\t", "  \t "])
@pytest.mark.parametrize("where", ["middle", "first", "last"])
def test_a_blank_field_is_an_empty_value(tmp_path, blank, where):
    rows = {"middle": f"0,1\n1,{blank}\n2,1\n", "first": f"{blank},1\n1,2\n", "last": f"0,1\n1,{blank}"}
    line = {"middle": 3, "first": 2, "last": 3}[where]
    col = 1 if where == "first" else 2
    path = _csv(tmp_path, "time,x\n" + rows[where])
    with pytest.raises(TraceError, match="empty value") as info:
        read_csv(path)
    assert (info.value.line, info.value.column) == (line, col)


def test_blanks_around_numbers_are_still_read(tmp_path):
    tr = read_csv(_csv(tmp_path, "time, x\n0, 1.5\n1 ,\t2\n"))
    assert tr.signals["x"].tolist() == [1.5, 2.0]


@pytest.mark.parametrize("digit", ["１", "١", "٣", "𝟙"])
def test_unicode_digits_in_a_trace_are_refused(tmp_path, digit):
    with pytest.raises(TraceError, match="is not a number.*ASCII digits") as info:
        read_csv(_csv(tmp_path, f"time,x\n0,1\n1,{digit}\n"))
    assert (info.value.line, info.value.column) == (3, 2)


def test_a_long_inline_formula_is_not_taken_for_a_file_name(capsys, trace):
    formula = " & ".join(["x > 0"] * 60)  # 478 characters: longer than NAME_MAX
    assert len(formula) >= 256
    assert _run(capsys, "check", formula, trace)[0] == 0
    assert _run(capsys, "print", "x > 0 & " + "y" * 300 + " < 1")[0] == 0
    assert "unexpected" in _error(capsys, "print", "x >\x00 0")


def test_header_names_are_escaped_in_messages(capsys, tmp_path):
    path = _csv(tmp_path, "time,x\x1b[2J,\x07bell\n0,1,2\n")
    line = _error(capsys, "check", "x > 0", path)
    assert "\x1b" not in line and "\x07" not in line
    assert "x\\x1b[2J" in line and "\\x07bell" in line
    line = _error(capsys, "check", "x > 0", path, "--time-column", "t\x1b")
    assert "\x1b" not in line


# --- output files -------------------------------------------------------------------------


def test_a_bad_plot_format_or_unit_label_fails_before_any_work(capsys, tmp_path, monkeypatch):
    def no_work(*args, **kwargs):
        raise AssertionError("the trace was read before the options were checked")

    monkeypatch.setattr("stl.traces.read_trace", no_work)
    missing = str(tmp_path / "never-read.csv")
    line = _error(capsys, "check", "x > 0", missing, "--plot", str(tmp_path / "p.xyz"))
    assert "cannot write '.xyz' files" in line
    line = _error(capsys, "check", "x > 0", missing, "--plot", str(tmp_path / "p.png"),
                  "--unit", "x=$\\frac$")
    assert line.startswith("stl: error: --unit x: cannot draw the label")
    assert not list(tmp_path.iterdir())


def test_mathtext_units_and_dollar_signs_in_names_still_plot(capsys, tmp_path):
    path = _csv(tmp_path, "t$,x\n0,1\n1,2\n", "a$b$.csv")
    png = tmp_path / "p.png"
    status, _, err = _run(capsys, "check", "x > 0", path, "--time-column", "t$", "--plot", str(png),
                          "--unit", "x=$m/s^2$", "--unit", "time=$\\mu s$")
    assert status == 0, err
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("option", ["--output", "--plot"])
def test_outputs_never_overwrite_an_input(capsys, tmp_path, trace, option):
    spec = tmp_path / "s.stl"
    spec.write_text("require r: G(x > 0)\n")
    before = {p: open(p, "rb").read() for p in (trace, spec)}
    link = tmp_path / "link.png"
    link.symlink_to(trace)
    hard = tmp_path / "hard.png"
    os.link(spec, hard)
    for target in (trace, str(spec), str(link), str(hard)):
        line = _error(capsys, "check", str(spec), trace, option, target)
        assert "is an input of this run" in line, line
    assert {p: open(p, "rb").read() for p in (trace, spec)} == before


def test_outputs_refuse_directories_and_replace_no_device(capsys, tmp_path, trace):
    assert "is a directory" in _error(capsys, "check", "x > 0", trace, "--output", str(tmp_path))
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    # A pipe or a character device is written in place, never replaced by a regular file.
    status, _, _ = _run(capsys, "check", "x > 0", trace, "--output", os.devnull)
    assert status == 0 and stat.S_ISCHR(os.stat(os.devnull).st_mode)
    dangling = tmp_path / "dangling.csv"
    dangling.symlink_to(tmp_path / "nowhere" / "x.csv")
    assert "symbolic link to nothing" in _error(capsys, "check", "x > 0", trace, "--output", str(dangling))
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_a_symlinked_output_writes_its_target_and_keeps_the_link(capsys, tmp_path, trace):
    real = tmp_path / "real.csv"
    real.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    assert _run(capsys, "check", "x > 0", trace, "--output", str(link))[0] == 0
    assert link.is_symlink() and real.read_text().startswith("time,phi\n")


def test_same_file_for_output_and_plot_is_refused(capsys, tmp_path, trace):
    out = str(tmp_path / "o.png")
    assert "same file" in "".join(_run(capsys, "check", "x > 0", trace, "--output", out, "--plot", out)[2])


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_written_files_respect_the_umask(capsys, tmp_path, trace, umask, mode):
    old = os.umask(umask)
    try:
        out, png = tmp_path / "r.csv", tmp_path / "p.png"
        assert _run(capsys, "check", "x > 0", trace, "--output", str(out), "--plot", str(png))[0] == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == mode
    assert stat.S_IMODE(png.stat().st_mode) == mode


def test_an_existing_output_keeps_its_mode_and_a_failed_write_leaves_it(tmp_path):
    from stl._output import atomic_write

    target = tmp_path / "keep.csv"
    target.write_text("old\n")
    target.chmod(0o640)
    atomic_write(target, lambda tmp: open(tmp, "w").write("new\n"))
    assert target.read_text() == "new\n" and stat.S_IMODE(target.stat().st_mode) == 0o640

    def fails(tmp):
        open(tmp, "w").write("half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space"):
        atomic_write(target, fails)
    assert target.read_text() == "new\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.csv"]  # no temporary left
