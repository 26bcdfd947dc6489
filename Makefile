# Quick start:  make demo   (train a short run on the default plugin, write its report and plots)
#               make test   (install the test extras and run the whole suite)
PY      ?= python3
VENV    ?= .venv
BIN     := $(VENV)/bin
TORCH   ?= torch==2.13.0

.PHONY: demo test bench lint clean venv reproduce

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

# torch is installed first and pinned, so that pip never resolves a multi-GB CUDA build.
$(VENV)/.installed-run: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q $(TORCH)
	$(BIN)/pip install -q -e ".[train]"
	touch $@

# stlrom builds from source and needs flex, bison, cmake and a C++ compiler.
$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	@for tool in flex bison cmake g++; do command -v $$tool >/dev/null || missing=1; done; \
	if [ -n "$$missing" ]; then \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq flex bison cmake g++ >/dev/null; fi
	$(BIN)/pip install -q $(TORCH)
	$(BIN)/pip install -q -e ".[test]" ruff
	touch $@ $(VENV)/.installed-run

demo: $(VENV)/.installed-run
	$(BIN)/advtrain --plugin platoon --out runs/demo
	@echo "report: runs/demo/report.md  plots: runs/demo/plots/"

test: $(VENV)/.installed-test
	$(BIN)/python -m pytest -q

bench: $(VENV)/.installed-test
	$(BIN)/python benchmarks/stl_monitors.py
	$(BIN)/python benchmarks/stl_torch.py
	$(BIN)/python benchmarks/train_speed.py

# Multi-seed studies of every built-in plugin (advsweep --seeds, on a local Ray), written into
# docs/results.md between its reproduce markers; SEEDS=5 for more.
SEEDS   ?= 3
reproduce: $(VENV)/.installed-test
	$(BIN)/python benchmarks/reproduce.py --seeds $(SEEDS)

lint: $(VENV)/.installed-test
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) runs build *.egg-info
