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
