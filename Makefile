# Quick start:  make demo  (runs the default study)   make test  (the whole suite)
# Both create or reuse .venv (Python >= 3.11) and install the package into it.
# make docs: the API reference and the tutorial (Sphinx, warnings as errors) in docs/_build/html.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test lint bench docs clean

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

# The docs need only the package and Sphinx (the docs extra, part of the test extra): no kernel compilation.
$(VENV)/.installed-docs: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -e ".[docs]"
	touch $@

demo: $(VENV)/.installed
	$(BIN)/idapbc run planar-ucdr --out results/planar-ucdr

test: $(VENV)/.installed-test
	$(BIN)/ruff check src tests benchmarks
	MPLBACKEND=Agg $(BIN)/python -m pytest src tests

lint: $(VENV)/.installed-test
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks

docs: $(VENV)/.installed-docs
	$(BIN)/sphinx-build -W --keep-going -b html docs docs/_build/html

bench: $(VENV)/.installed
	$(BIN)/python benchmarks/bench_planar.py

clean:
	rm -rf $(VENV) results .pytest_cache docs/_build
