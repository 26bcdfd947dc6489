"""Fuzzing ``stl``: random formulas, formula text, mutated CSV traces and command lines.

Each class checks the three promises of issue 14 on every input it tries: no traceback (only
the package's own ``STLError`` escapes the library, and the command line exits 0, 1 or 2 with
its one-line message), no silent wrong value (results agree with an independent truth: the
brute-force reference evaluator, the other backend, a plain CSV reader written here), no
damaged file (the inputs of a command are byte-for-byte unchanged, and no temporary file is
left behind).

Fast by default (a few dozen inputs per class). The deep profile tries many more and bigger
inputs::

    STL_FUZZ=deep python -m pytest tests/stl/test_fuzz.py -m "slow or not slow"

With ``STL_FUZZ_REPORT=counts.json`` the number of inputs tried per class is written there.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import math
import os
import re
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stl import parse
from stl import syntax as S
from stl.cli import main
from stl.errors import STLError, TraceError
from stl.traces import read_csv

from . import reference
from .strategies import formulas, traces

DEEP = os.environ.get("STL_FUZZ", "") == "deep"
FUZZ = settings(
    max_examples=600 if DEEP else 40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                           HealthCheck.function_scoped_fixture],
    derandomize=not DEEP,  # the default run is the same every time (CI); deep runs explore
)

COUNTS: dict[str, Counter] = {}


def _count(kind: str, outcome: str) -> None:
    COUNTS.setdefault(kind, Counter())[outcome] += 1


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    path = os.environ.get("STL_FUZZ_REPORT")
    if path:
        Path(path).write_text(json.dumps({k: dict(v) for k, v in COUNTS.items()}, indent=2) + "\n")


# --- formulas: the semantics on random formulas, extreme intervals and sampling ------------

_HUGE = st.sampled_from([0.0, 5e-324, 1e-320, 0.5, 1.0, 2.0, 1e300, 1e308, math.inf])


@st.composite
def _extreme_intervals(draw) -> S.Interval:
    lo, hi = sorted((draw(_HUGE), draw(_HUGE)))
    if math.isinf(lo):
        lo = 1e308
    return S.Interval(lo, hi)


def _with_extreme_intervals(phi: S.Formula, draw) -> S.Formula:
    """``phi`` with some intervals replaced by extreme ones (huge, tiny, subnormal)."""

    def swap(node: S.Node, kids: tuple) -> S.Node:
        names = [f.name for f in dataclasses.fields(node) if isinstance(getattr(node, f.name), S.Node)]
        changes = dict(zip(names, kids))
        if isinstance(getattr(node, "interval", None), S.Interval) and draw(st.booleans()):
            changes["interval"] = draw(_extreme_intervals())
        return dataclasses.replace(node, **changes)

    return phi.fold(swap)


@FUZZ
@given(phi=formulas(max_leaves=8 if DEEP else 5), trace=traces(max_len=30 if DEEP else 12),
       data=st.data())
def test_random_formulas_agree_with_the_reference_and_across_backends(phi, trace, data):
    signals, time = trace
    if data.draw(st.booleans()):
        phi = _with_extreme_intervals(phi, data.draw)
    assert parse(str(phi)) == phi
    dt = data.draw(st.sampled_from([None, 0.5, 1e-320, 1e300]))
    if dt is not None:
        time = np.arange(len(time)) * dt
    expected = reference.robustness(phi, signals, time)
    got = phi.robustness(signals, time)
    np.testing.assert_array_equal(got, expected)
    tensors = {k: torch.tensor(v) for k, v in signals.items()}
    np.testing.assert_array_equal(phi.robustness(tensors, time).numpy(), expected)
    if dt is not None:
        np.testing.assert_array_equal(phi.robustness(signals, dt=dt), expected)
    _count("formulas (semantics)", "inputs")


# --- formula text: whatever is typed, a formula or one clear error --------------------------

_TOKENS = [
    "x", "y", "z", "p", "G", "F", "U", "H", "O", "S", "always", "until", "not", "and", "or",
    "(", ")", "[", "]", ",", ":", "!", "&", "|", "->", "<->", "<", "<=", ">", ">=", "==", "!=",
    "+", "-", "*", "/", "abs", "true", "false", "inf", "0", "1", "0.5", "2.5e3", "1e308",
    "1e-320", "1e400", "5e-324", ".5", "1.", "１", "١", "%", "=", ";", "\x1b", "\t", "\n",
    "#c\n", "é", "_a", "x1",
]


@st.composite
def _formula_text(draw) -> str:
    parts = draw(st.lists(st.sampled_from(_TOKENS), max_size=40 if DEEP else 20))
    text = " ".join(parts)
    if draw(st.integers(0, 9)) == 0:  # now and then, deep nesting or a long flat chain
        k = draw(st.integers(1, 3000 if DEEP else 600))
        shape = draw(st.sampled_from(["G[0,1](", "!(", "("]))
        text = shape * k + (text or "x > 0") + ")" * k
    elif draw(st.integers(0, 9)) == 0:
        text = " & ".join([text or "x > 0"] * draw(st.integers(2, 2000 if DEEP else 300)))
    return text


@FUZZ
@given(text=_formula_text(), trace=traces(max_len=8))
def test_any_formula_text_parses_or_fails_cleanly(text, trace):
    signals, time = trace
    try:
        phi = parse(text, params={"p": 1.5})
    except STLError as err:
        assert "\n" not in str(err) and "\x1b" not in str(err)
        _count("formula text", "clean error")
        return
    _count("formula text", "parsed")
    again = parse(str(phi))
    assert again == phi
    try:
        expected = phi.robustness(signals, time)
    except STLError:
        _count("formula text", "evaluation refused")
        with pytest.raises(STLError):
            phi.robustness({k: torch.tensor(v) for k, v in signals.items()}, time)
        return
    got = phi.robustness({k: torch.tensor(v) for k, v in signals.items()}, time).numpy()
    np.testing.assert_array_equal(got, expected)


# --- traces: a mutated CSV is read exactly as written, or refused with a located error ------

_NUMBER = re.compile(r"[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?|[+-]?(inf|infinity|nan)",
                     re.IGNORECASE)


def _plain_reader(data: bytes, time_column: str = "time"):
    """An independent, slow reader of the documented CSV format (None: must be refused)."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        text = data.decode("utf-8", errors="replace")
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    rows = [ln for ln in lines if ln.strip(" \t\x0b\x0c")]
    if not rows:
        return None
    names = []
    for field in rows[0].split(","):
        name = field.strip()
        if len(name) >= 2 and name[0] == name[-1] and name[0] in "\"'":
            name = name[1:-1].strip()
        names.append(name)
    if not all(names) or len(set(names)) != len(names) or time_column not in names:
        return None
    values = []
    for row in rows[1:]:
        fields = [f.strip() for f in row.split(",")]
        if len(fields) != len(names) or not all(_NUMBER.fullmatch(f) for f in fields):
            return None
        numbers = [float(f) for f in fields]
        if not all(math.isfinite(v) for v in numbers):
            return None
        values.append(numbers)
    if not values:
        return None
    columns = {n: np.array([r[i] for r in values]) for i, n in enumerate(names)}
    time = columns.pop(time_column)
    if np.any(np.diff(time) <= 0):
        return None
    return time, columns


_MUTATIONS = [b" ", b"\t", b"", b",", b"\n", b"\r\n", b"\xef\xbc\x91", b"\xd9\xa1", b"1_0", b"nan",
              b"inf", b"1e400", b"-", b"+", b".", b"e5", b"\x1b[2J", b"\x00", b'"', b"x", b"\xff",
              b"1e-320", b"9" * 400, b"0x10"]


@st.composite
def _mutated_csv(draw) -> bytes:
    n = draw(st.integers(1, 12))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    header = b"time,x,y"
    rows = [b"%d,%s,%s" % (i, repr(float(a)).encode(), repr(float(b)).encode())
            for i, (a, b) in enumerate(rng.normal(size=(n, 2)).round(3))]
    data = bytearray(b"\n".join([header, *rows]) + b"\n")
    for _ in range(draw(st.integers(0, 3))):
        at = draw(st.integers(0, len(data)))
        cut = draw(st.integers(0, 3))
        data[at : at + cut] = draw(st.sampled_from(_MUTATIONS))
    return bytes(data)


@FUZZ
@given(data=_mutated_csv())
def test_mutated_csv_is_read_exactly_or_refused(data):
    expected = _plain_reader(data)
    try:
        tr = read_csv(io.BytesIO(data))
    except TraceError as err:
        assert "\n" not in str(err) and "\x1b" not in str(err)
        _count("traces (mutated CSV)", "refused")
        return
    assert expected is not None, f"read a trace the format refuses: {data!r}"
    time, columns = expected
    np.testing.assert_array_equal(tr.time, time)
    assert tr.names == tuple(columns)
    for name, values in columns.items():
        np.testing.assert_array_equal(tr.signals[name], values)
    _count("traces (mutated CSV)", "read")


# --- command lines: statuses 0/1/2, one line, inputs intact, no stray files ----------------

_SPEC = "param c = 0.5\nrequire a: G[0,2](x > -c)\nrequire b: F(y < 1) weight 2\n"


@st.composite
def _argv(draw, root: str) -> list[str]:
    files = {"spec": f"{root}/s.stl", "trace": f"{root}/t.csv", "dir": root, "null": os.devnull,
             "missing": f"{root}/none.csv", "new": f"{root}/out.csv", "png": f"{root}/p.png"}
    command = draw(st.sampled_from(["check", "check", "check", "print", "signals", "bogus"]))
    spec = draw(st.sampled_from([files["spec"], "G(x > 0)", "x >", "G[0,1e308](x>0)",
                                 " & ".join(["x > 0"] * 80), files["trace"], files["dir"],
                                 "y < c", "\x1b[2J", "G" * 300 + ".stl"]))
    argv = [command, spec]
    if command == "check":
        argv.append(draw(st.sampled_from([files["trace"], files["missing"], files["dir"], "-",
                                          files["spec"]])))
    options = st.sampled_from([
        ["-p", "c=1"], ["-p", "G=1"], ["-p", "c=１"], ["-p", "c"], ["-p", "zz=1"],
        ["--dt", "0.5"], ["--dt", "1e-320"], ["--dt", "1e308"], ["--dt", "-1"], ["--dt", "nan"],
        ["--time-column", "tt"], ["--json"], ["--debug"],
        ["--output", files["new"]], ["--output", files["trace"]], ["--output", files["spec"]],
        ["--output", files["dir"]], ["--output", files["null"]], ["--plot", f"{root}/p.xyz"],
        ["--unit", "x=$\\frac$"], ["--unit", "x=m"], ["--unit", "bad"], ["--format", "csv"],
        ["--plot", files["trace"]],
    ])
    for extra in draw(st.lists(options, max_size=3)):
        argv += extra
    return argv


@FUZZ
@given(data=st.data())
def test_random_command_lines(data, monkeypatch):
    monkeypatch.delenv("STL_ADVERSARIAL_DEBUG", raising=False)
    with tempfile.TemporaryDirectory() as root:
        Path(root, "s.stl").write_text(_SPEC)
        Path(root, "t.csv").write_text("time,x,y\n0,1,0\n0.5,2,0.5\n1,-1,2\n")
        before = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in Path(root).iterdir()}
        argv = data.draw(_argv(root))
        monkeypatch.setattr("sys.stdin", io.StringIO("time,x,y\n0,1,1\n"))
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            status = main(argv)
        message = err.getvalue()
        assert status in (0, 1, 2), message
        assert "Traceback" not in message
        if status == 2:
            assert re.search(r"^stl( \w+)?: error: ", message, re.M), message
        after = {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
                 for p in Path(root).iterdir() if p.is_file()}
        inputs = argv[1:3] if argv[0] == "check" else argv[1:2]
        for name in before:  # the inputs of the run survive, byte for byte
            if str(Path(root, name)) in inputs:
                assert after.get(name) == before[name], (argv, name)
            elif after.get(name) != before[name]:  # another file changes only if named as output
                assert str(Path(root, name)) in argv[3:], (argv, name)
        stray = set(after) - set(before) - {"out.csv", "p.png"}
        assert not stray, (argv, stray)  # no temporary file left behind
        if "out.csv" in after:
            table = Path(root, "out.csv").read_text().splitlines()
            assert table[0].startswith("time,") and len(table) >= 2
        _count("command lines", f"exit {status}")
