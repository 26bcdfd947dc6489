"""Test configuration shared by every test package."""

import os

import matplotlib

# Plots in tests are written to files, never shown.
matplotlib.use("Agg")
os.environ.setdefault("MPLBACKEND", "Agg")


def load_benchmark(name: str):
    """The script ``benchmarks/NAME.py`` as a module (benchmarks/ is not a package)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
