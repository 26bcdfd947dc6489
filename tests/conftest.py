"""Test configuration shared by every test package."""

import os

import matplotlib

# Plots in tests are written to files, never shown.
matplotlib.use("Agg")
os.environ.setdefault("MPLBACKEND", "Agg")
