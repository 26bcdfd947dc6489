# Quick start:  make demo   (train a short run on the default plugin, write its report and plots)
#               make test   (install the test extras and run the whole suite)
#               make test-torch-latest   (the suite on the newest torch the registry serves)
PY      ?= python3
VENV    ?= .venv
BIN     := $(VENV)/bin
TORCH   ?= torch==2.13.0
LATEST  ?= .venv-torch-latest

.PHONY: demo test test-torch-latest bench lint clean venv reproduce grammar

# stlrom builds from source and needs flex, bison, cmake and a C++ compiler.
define build_tools
	@for tool in flex bison cmake g++; do command -v $$tool >/dev/null || missing=1; done; \
	if [ -n "$$missing" ]; then \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq flex bison cmake g++ >/dev/null; fi
endef

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

# torch is installed first and pinned, so that pip never resolves a multi-GB CUDA build.
$(VENV)/.installed-run: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q $(TORCH)
	$(BIN)/pip install -q -e ".[train]"
	touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(build_tools)
	$(BIN)/pip install -q $(TORCH)
	$(BIN)/pip install -q -e ".[test]" ruff
	touch $@ $(VENV)/.installed-run

demo: $(VENV)/.installed-run
	$(BIN)/advtrain --plugin platoon --out runs/demo
	@echo "report: runs/demo/report.md  plots: runs/demo/plots/"

test: $(VENV)/.installed-test
	$(BIN)/python -m pytest -q

# A separate venv with the newest torch pip resolves (a multi-GB CUDA build on Linux; CI keeps the
# pinned one). The wheel test is left out: it installs the pinned torch, it tests packaging.
test-torch-latest: pyproject.toml
	$(build_tools)
	$(PY) -m venv $(LATEST)
	$(LATEST)/bin/pip install -q --upgrade pip
	$(LATEST)/bin/pip install -q --upgrade torch
	$(LATEST)/bin/pip install -q -e ".[test]"
	$(LATEST)/bin/python -c "import torch; print('torch', torch.__version__)"
	$(LATEST)/bin/python -m pytest -q --deselect tests/test_wheel.py

bench: $(VENV)/.installed-test
	$(BIN)/python benchmarks/stl_monitors.py
	$(BIN)/python benchmarks/stl_online.py
	$(BIN)/python benchmarks/stl_torch.py
	$(BIN)/python benchmarks/train_speed.py

# Multi-seed studies of every built-in plugin (advsweep --seeds, on a local Ray), written into
# docs/results.md between its reproduce markers; SEEDS=5 for more; ARGS for the script's options,
# e.g. ARGS="--plugins platoon --set iterations=2 --out /tmp/smoke" for a smoke run.
SEEDS   ?= 3
ARGS    ?=
reproduce: $(VENV)/.installed-test
	$(BIN)/python benchmarks/reproduce.py --seeds $(SEEDS) $(ARGS)

lint: $(VENV)/.installed-test
	$(BIN)/ruff check .

# After editing stl/grammar.lark: rebuild the stored parser tables (tests/stl/test_grammar.py checks).
grammar: $(VENV)/.installed-run
	$(BIN)/python -c "from stl._grammar import main; main()"

clean:
	rm -rf $(VENV) $(LATEST) runs build *.egg-info
