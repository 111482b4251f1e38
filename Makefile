# Quick start:  make demo  (runs the default study)   make test  (the whole suite)
# Both create or reuse .venv (Python >= 3.11) and install the package into it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test lint bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -e .
	@echo "compiling the simulation kernel (numba, once per installation: about 40 s) ..."
	$(BIN)/idapbc warmup
	touch $@

$(VENV)/.installed-test: pyproject.toml $(VENV)/.installed
	$(BIN)/python -m pip install -e ".[test]"
	touch $@

demo: $(VENV)/.installed
	$(BIN)/idapbc run planar-ucdr --out results/planar-ucdr

test: $(VENV)/.installed-test
	$(BIN)/ruff check src tests benchmarks
	MPLBACKEND=Agg $(BIN)/python -m pytest src tests

lint: $(VENV)/.installed-test
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks

bench: $(VENV)/.installed
	$(BIN)/python benchmarks/bench_planar.py

clean:
	rm -rf $(VENV) results .pytest_cache
