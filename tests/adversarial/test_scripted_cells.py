"""benchmarks/scripted_cells.py: the scripted cells of adveval's table, without the attacker."""

from __future__ import annotations

import json

from adversarial.cli import train_main
from tests.adversarial.conftest import FAST
from tests.conftest import load_benchmark


def _script():
    return load_benchmark("scripted_cells")


def test_scripted_cells_are_adveval_s(registered_toy, tmp_path, capsys):
    out = tmp_path / "run"
    sets = [a for s in FAST for a in ("--set", s)]
    assert train_main(["--plugin", "toy", "--no-progress", "--out", str(out), "--seed", "1", *sets]) == 0
    report = json.loads((out / "report.json").read_text())
    expected = {(r["controller"], r["environment"], r["requirement"]): r["satisfied_fraction"]
                for r in report["evaluation"] if r["test_set"] == "all" and r["environment"] != "attacker"}
    script = _script()
    rows = script.scripted_cells(out, baselines=True)
    got = {(r["controller"], r["environment"], r["requirement"]): r["satisfied_fraction"] for r in rows}
    assert got == expected and len({k[0] for k in got}) > 1
    assert {r["controller"] for r in script.scripted_cells(out)} == {"defender"}

    capsys.readouterr()
    assert script.main([str(out), "--json", str(tmp_path / "cells.json")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("| run | controller |") and "worst" in lines[0] and len(lines) == 3
    assert json.loads((tmp_path / "cells.json").read_text())[str(out)] == json.loads(json.dumps(
        script.scripted_cells(out)))


def test_scripted_cells_refuses_a_non_run(tmp_path, capsys):
    assert _script().main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("scripted_cells: error:") and "Traceback" not in err and len(err.splitlines()) == 1
