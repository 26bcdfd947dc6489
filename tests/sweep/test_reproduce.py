"""benchmarks/reproduce.py: the block it rewrites in docs/results.md and its figure table."""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _reproduce():
    spec = importlib.util.spec_from_file_location("reproduce", ROOT / "benchmarks" / "reproduce.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_figure_script_exists_and_every_builtin_plugin_is_known():
    r = _reproduce()
    for script, _ in r.FIGURE_SCRIPTS.values():
        assert (ROOT / script).is_file(), script
    assert set(r.FIGURE_SCRIPTS) <= set(r.builtin_plugins())
    assert len(r.PAPER_FIGURES) == 7  # the paper's seven figures (Figs. 2-8)


def test_paper_figures_link_what_was_drawn_and_name_what_was_not(tmp_path):
    r = _reproduce()
    (tmp_path / "cartpole").mkdir()
    (tmp_path / "cartpole" / "fixed_env.png").write_bytes(b"png")
    (tmp_path / "platoon-trajectory.png").write_bytes(b"png")
    table = "\n".join(r.paper_figures(tmp_path))
    assert "[cartpole/fixed_env.png](figures/cartpole/fixed_env.png)" in table
    assert "[platoon-trajectory.png](figures/platoon-trajectory.png)" in table
    assert "platoon-energy/fig8.png (not drawn)" in table
    assert table.count("\n| `") == 7


def test_results_block_is_replaced_and_the_rest_kept(tmp_path):
    r = _reproduce()
    path = tmp_path / "results.md"
    path.write_text(f"# Results\n\nhand-written intro\n\n{r.BEGIN}\nold tables\n{r.END}\n\nafter\n")
    args = argparse.Namespace(seeds=3)
    r.write_results(["new table"], path, args)
    text = path.read_text()
    assert "old tables" not in text and "new table" in text
    assert text.startswith("# Results\n\nhand-written intro") and text.endswith("after\n")
    r.write_results(["newer"], path, args)  # idempotent: one block
    assert path.read_text().count(r.BEGIN) == 1 and "newer" in path.read_text()


def _row(controller, environment, test_set, mean, requirement="distance"):
    return {"controller": controller, "environment": environment, "test_set": test_set,
            "requirement": requirement, "n": 2, "mean": mean, "min": mean, "max": mean}


def test_glance_compares_the_worst_environment_on_the_states_not_lost(tmp_path):
    import json

    r = _reproduce()
    rows = [_row("defender", "attacker", "not lost", 0.972), _row("defender", "pulse", "not lost", 0.99),
            _row("defender", "attacker", "all", 0.10),  # other test sets are not compared
            _row("pid", "attacker", "not lost", 0.98), _row("pid", "pulse", "not lost", 0.96),
            _row("cth", "attacker", "not lost", 0.975), _row("cth", "pulse", "not lost", 1.0)]
    (tmp_path / "study.json").write_text(json.dumps({"seeds": [0, 1], "rows": rows}))
    assert r.glance("toy", tmp_path) == ["| toy | distance | 2 | 0.972 | 0.975 (cth) | tie |"]
    rows[0]["mean"] = 0.90
    (tmp_path / "study.json").write_text(json.dumps({"seeds": [0, 1], "rows": rows}))
    assert r.glance("toy", tmp_path)[0].endswith("| 0.900 | 0.975 (cth) | worse |")


def test_energy_table_is_the_mean_and_range_over_seeds():
    r = _reproduce()
    rec = lambda d, p: {"energy": {"defender": {"pulse": {"kwh_per_100km": d}},  # noqa: E731
                                   "pid_energy": {"pulse": {"kwh_per_100km": p}}}}
    lines = r.energy_table({0: rec(12.0, 15.0), 1: rec(14.0, 15.0)})
    assert "| defender | 13.0 (12.0 to 14.0) |" in lines and "| pid_energy | 15.0 |" in lines
    assert r.energy_table({}) == []


def test_readme_block_links_the_figures_that_exist(tmp_path):
    r = _reproduce()
    readme, results = tmp_path / "README.md", tmp_path / "docs" / "results.md"
    (tmp_path / "docs" / "figures" / "platoon-energy").mkdir(parents=True)
    (tmp_path / "docs" / "figures" / "platoon-energy" / "fig3.png").write_bytes(b"png")
    readme.write_text(f"# x\n\n## Results\n\n{r.BEGIN}\nold\n{r.END}\n\nrest\n")
    r.write_readme(["| p | d | 3 | 1.000 | 1.000 (pid) | tie |"], ["platoon-energy", "platoon"],
                   readme, results, argparse.Namespace(seeds=3))
    text = readme.read_text()
    assert "old" not in text and text.endswith("rest\n") and "| p | d | 3 |" in text
    assert "(docs/figures/platoon-energy/fig3.png)" in text and "fig8" not in text


def test_a_plugin_without_a_study_keeps_its_previous_section(tmp_path):
    """Rerunning one plugin's study must not erase the other plugins' tables and README rows."""
    r = _reproduce()
    results, readme = tmp_path / "results.md", tmp_path / "README.md"
    block = ["", "## Multi-seed studies", "", "### alpha: default recipe over 3 seeds", "", "alpha table", "",
             "### beta: default recipe over 3 seeds", "", "beta table", "", "Energy of beta", "",
             "### The paper's figures and ours", "", "figures"]
    results.write_text("# Results\n\n" + r.BEGIN + "\n".join(block) + "\n" + r.END + "\n")
    readme.write_text(f"# x\n\n{r.BEGIN}\n| alpha | d | 3 | 1.0 |\n| beta | d | 3 | 0.9 |\n{r.END}\n")
    previous = r.Previous(results, readme)
    sections, rows, done = [], [], []
    previous.carry("beta", "not asked for", sections, rows, done)
    assert sections[0] == "### beta: default recipe over 3 seeds" and "beta table" in sections
    assert "Energy of beta" in sections and "alpha table" not in sections and not any("paper" in s for s in sections)
    assert sections[2].startswith(r.Previous.NOTE) and rows == ["| beta | d | 3 | 0.9 |"] and done == ["beta"]
    # Kept twice: one note, not two.
    results.write_text("# Results\n\n" + r.BEGIN + "\n".join(sections) + "\n" + r.END + "\n")
    again: list[str] = []
    r.Previous(results, readme).carry("beta", "no study in runs/beta", again, [], [])
    assert sum(s.startswith(r.Previous.NOTE) for s in again) == 1 and "no study in runs/beta" in again[2]
    assert again[3:] == sections[3:]
    # A plugin with no earlier section is left out.
    none: list[str] = []
    previous.carry("gamma", "not asked for", none, rows, done)
    assert none == [] and done == ["beta"]
