"""The worked example of docs/plugins.md runs and conforms."""

import re
import types
from pathlib import Path

from adversarial.checks import check_system

DOC = Path(__file__).resolve().parents[2] / "docs" / "plugins.md"


def test_plugin_example_conforms():
    [code] = [c for c in re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)
              if "class DoubleIntegrator" in c]
    module = types.ModuleType("doc_example")
    module.__file__ = str(Path(__file__).with_name("toy.py"))  # its toy.stl is the doc's spec
    exec(compile(code, str(DOC), "exec"), module.__dict__)
    check_system(module.DoubleIntegrator())
