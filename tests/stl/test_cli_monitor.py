"""``stl monitor``: verdicts on a live pipe and a growing file, as soon as they are decided."""

from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from stl.cli import main

ROOT = Path(__file__).resolve().parents[2]
SPEC = """\
param limit = 3
require bounded: G[0, 2](x <= limit & x >= -limit)
require reaches: F[0, 4](y > 0.5)
"""

# Writes the header and 8 rows, then waits for the file named by argv[1] before writing the
# rest: whatever the monitor prints before that was printed while the stream was still open.
MAKE_SAMPLES = """\
import os, sys, time
print("time,x,y", flush=True)
for k in range(20):
    if k == 8:
        deadline = time.monotonic() + 30
        while not os.path.exists(sys.argv[1]) and time.monotonic() < deadline:
            time.sleep(0.02)
    x = 4.0 if k == 12 else 1.0
    print(f"{k * 0.5},{x},{1.0 if k % 5 == 0 else 0.0}", flush=True)
"""


def _env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


class _Lines:
    """A process's stdout lines, readable with a timeout (a thread drains the pipe)."""

    def __init__(self, stream) -> None:
        self.q: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._drain, args=(stream,), daemon=True).start()

    def _drain(self, stream) -> None:
        for line in stream:
            self.q.put(line.rstrip("\n"))
        self.q.put(None)

    def next(self, timeout: float = 30.0) -> str | None:
        return self.q.get(timeout=timeout)

    def rest(self, timeout: float = 30.0) -> list[str]:
        out = []
        while (line := self.next(timeout)) is not None:
            out.append(line)
        return out


def test_live_pipe(tmp_path):
    """``python make_samples.py | stl monitor spec.stl -``: verdicts arrive mid-stream."""
    (tmp_path / "make_samples.py").write_text(MAKE_SAMPLES)
    (tmp_path / "spec.stl").write_text(SPEC)
    go = tmp_path / "go"
    gen = subprocess.Popen([sys.executable, "make_samples.py", str(go)], cwd=tmp_path,
                           stdout=subprocess.PIPE)
    mon = subprocess.Popen([sys.executable, "-m", "stl", "monitor", "spec.stl", "-"], cwd=tmp_path,
                           stdin=gen.stdout, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True, env=_env())
    gen.stdout.close()  # the monitor holds the read end now
    lines = _Lines(mon.stdout)
    try:
        # 'bounded' at t = 0 is final once a sample is past t = 2, within the first 8 rows;
        # 'reaches' needs one past t = 4, which the generator holds back.
        first = lines.next()
        assert first == "bounded: satisfied (robustness 2), decided at t = 2.5"
        assert not go.exists() and gen.poll() is None  # the generator is still waiting
        go.touch()
        rest = lines.rest()
    finally:
        go.touch()
        gen.wait(timeout=60)
        mon.wait(timeout=60)
    assert rest == [
        "reaches: satisfied (robustness 0.5), decided at t = 4.5",
        "bounded: fails from t = 4 (robustness -1), known at t = 6.5",
        "reaches: fails from t = 8 (robustness -0.5), known at t = 9.5",
        "<stdin>: 20 samples, t = 0 .. 9.5",
        "SATISFIED: all 2 requirement(s) hold",
    ]
    assert mon.returncode == 0 and mon.stderr.read() == ""


def test_follow_a_growing_file(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("time,x\n0,1\n1,2\n2,1\n3,")  # the last row is still being written
    mon = subprocess.Popen(
        [sys.executable, "-m", "stl", "monitor", "G[0,1](x <= 3)", str(path), "--follow",
         "--idle", "1.5", "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
    )
    lines = _Lines(mon.stdout)
    first = json.loads(lines.next())
    assert first == {"event": "verdict", "requirement": "phi", "satisfied": True,
                     "robustness": 1.0, "decided_at": 2.0, "at_end": False}
    with path.open("a") as f:
        f.write("5\n4,0\n")
        f.flush()
    events = [json.loads(line) for line in lines.rest()]
    mon.wait(timeout=30)
    assert events[0] == {"event": "violation", "requirement": "phi", "time": 2.0,
                         "robustness": -2.0, "known_at": 4.0}
    assert events[-1]["event"] == "end" and events[-1]["samples"] == 5
    assert events[-1]["requirements"][0]["first_violation"] == 2.0
    assert mon.returncode == 0


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return status, out, err


@pytest.mark.parametrize("interpolation", ["samples", "previous"])
def test_same_verdicts_as_check(capsys, tmp_path, interpolation):
    rng = np.random.default_rng(3)
    n = 2500  # more than one block of rows from a regular file
    t = np.cumsum(rng.uniform(0.05, 0.2, n))
    x = np.cumsum(rng.normal(size=n)) * 0.1
    csv = tmp_path / "t.csv"
    csv.write_text("time,x,y\n" + "".join(f"{a!r},{b!r},{-b!r}\n" for a, b in zip(t.tolist(), x.tolist())))
    spec = tmp_path / "s.stl"
    spec.write_text("require a: G[0, 3](x < 2)\nrequire b: H[0, 1](y > -1) | F[1, 2](x > 0)\n")
    flag = ("--interpolation", interpolation)
    status, out, _ = _run(capsys, "check", str(spec), str(csv), "--json", *flag)
    expected = json.loads(out)
    status2, out2, _ = _run(capsys, "monitor", str(spec), str(csv), "--json", *flag)
    end = json.loads(out2.splitlines()[-1])
    assert status2 == status
    for want, got in zip(expected["requirements"], end["requirements"]):
        assert (got["name"], got["satisfied"]) == (want["name"], want["satisfied"])
        assert got["robustness"] == want["robustness"]
        assert got["first_violation"] == want["first_violation"]


def test_bad_row_is_one_line_and_status_2(capsys, tmp_path):
    csv = tmp_path / "t.csv"
    csv.write_text("time,x\n0,1\n1,2\n2,oops\n3,1\n")
    status, out, err = _run(capsys, "monitor", "G[0,1](x <= 3)", str(csv))
    assert status == 2
    assert err == f"stl: error: {csv}:4:2: column 'x': 'oops' is not a number\n"


@pytest.mark.parametrize(
    ("rows", "warning"),
    [
        ("2,oops\n", "4:2: column 'x': 'oops' is not a number"),
        ("0.5,1\n", "4:1: column 'time': time must be strictly increasing, but 0.5 follows 1"),
        ("2,1,7\n", "4: expected 2 fields, got 3"),
    ],
)
def test_keep_going_skips_bad_rows(capsys, tmp_path, rows, warning):
    csv = tmp_path / "t.csv"
    csv.write_text("time,x\n0,1\n1,4\n" + rows + "3,1\n4,5\n")
    status, out, err = _run(capsys, "monitor", "G[0,1](x <= 3)", str(csv), "--keep-going")
    assert err == f"stl: warning: skipped row: {csv}:{warning}\n"
    assert status == 1
    assert out.splitlines()[-2:] == [f"{csv}: 4 samples, t = 0 .. 4, 1 bad row(s) skipped",
                                     "VIOLATED: 1 of 1 requirement(s) fail (phi)"]


def test_nan_robustness_row_is_refused_by_every_requirement(capsys, tmp_path):
    csv = tmp_path / "t.csv"
    csv.write_text("time,x,y\n0,1,1\n1,0,0\n2,1,1\n")
    spec = tmp_path / "s.stl"
    spec.write_text("require a: H[0,1](x > 0)\nrequire b: H[0,1](x / y > 0)\n")
    status, out, err = _run(capsys, "monitor", str(spec), str(csv), "--keep-going", "--json")
    assert "skipped row: " in err and ":3: the robustness of 'x / y > 0' is NaN" in err
    end = json.loads(out.splitlines()[-1])
    assert end["samples"] == 2 and status == 0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["G(x <= 3)"], "needs bounded future operators: G[0, inf]"),
        (["G[0,1](z <= 3)"], "unknown signal 'z'"),
        (["G[0,1](x <= 3)", "--time-column", "t"], "no column named 't'"),
        (["G[0,1](x <= 3)", "--idle", "2"], "--idle needs --follow"),
        (["G[0,1](F[0,1](x <= 3))", "--interpolation", "previous"], "is inside 'G[0, 1]"),
    ],
)
def test_bad_usage(capsys, tmp_path, argv, message):
    csv = tmp_path / "t.csv"
    csv.write_text("time,x\n0,1\n")
    status, out, err = _run(capsys, "monitor", argv[0], str(csv), *argv[1:])
    assert status == 2 and message in err and err.startswith("stl: error: ")


def test_empty_stream(capsys, tmp_path):
    csv = tmp_path / "t.csv"
    csv.write_text("time,x\n")
    status, _, err = _run(capsys, "monitor", "G[0,1](x <= 3)", str(csv))
    assert status == 2 and "no data rows" in err


def test_dt_without_time_column(capsys, tmp_path):
    csv = tmp_path / "t.csv"
    csv.write_text("x\n1\n2\n5\n0\n")
    status, out, _ = _run(capsys, "monitor", "G[0,0.1](x <= 3)", str(csv), "--dt", "0.1")
    assert status == 0
    assert out.splitlines()[:2] == ["phi: satisfied (robustness 1), decided at t = 0.2",
                                    "phi: fails from t = 0.1 (robustness -2), known at t = 0.3"]


def test_dt_takes_ascii_numbers_only(capsys, tmp_path):
    """The same argument type as ``stl check``: a full-width digit is refused, not read as 1."""
    csv = tmp_path / "t.csv"
    csv.write_text("x\n1\n")
    status, _, err = _run(capsys, "monitor", "G[0,1](x <= 3)", str(csv), "--dt", "\uff11")
    assert status == 2 and "expected a positive number" in err


def test_early_verdicts_once_certain(capsys, tmp_path):
    csv = tmp_path / "t.csv"
    csv.write_text("time,x\n0,1\n1,2\n2,5\n3,0\n4,0\n")
    status, out, _ = _run(capsys, "monitor", "G[0,3](x <= 3)", str(csv), "--early")
    lines = out.splitlines()
    assert status == 1
    assert lines[0] == "phi: will be violated (robustness <= -2), certain at t = 2"
    assert lines[1] == "phi: violated (robustness -2), decided at t = 4"  # final one sample later
    status, out, _ = _run(capsys, "monitor", "F[0,3](x > 3)", str(csv), "--early", "--json")
    events = [json.loads(line) for line in out.splitlines()]
    assert status == 0
    assert events[0] == {"event": "certain", "requirement": "phi", "satisfied": True,
                         "lower": 2.0, "upper": "inf", "known_at": 2.0}
    assert events[1]["event"] == "verdict" and events[1]["decided_at"] == 4.0
