# pdpso: the two set-up commands are `make reproduce` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
RESULTS ?= results/paper

.PHONY: reproduce publish test test-fast lint bench clean

$(BIN)/python:
	$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11) and "pdpso needs Python >= 3.11")'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@ $(VENV)/.installed

reproduce: $(VENV)/.installed
	$(BIN)/pdpso reproduce --out $(RESULTS) --overwrite

# Copy the reproduction's report and figures into docs/ (after `make reproduce`).
publish: $(VENV)/.installed
	$(BIN)/python -m pdpso.paper

test: $(VENV)/.installed-test
	$(BIN)/ruff check pdpso tests benchmarks examples
	$(BIN)/ruff format --check pdpso tests benchmarks examples
	$(BIN)/python -m pytest

# The inner loop: the same checks without the tests marked slow (real arms, the paper's
# reproduction, worker kills, subprocesses, the second numerical path); CI runs `make test`.
test-fast: $(VENV)/.installed-test
	$(BIN)/ruff check pdpso tests benchmarks examples
	$(BIN)/ruff format --check pdpso tests benchmarks examples
	$(BIN)/python -m pytest -m "not slow"

lint: $(VENV)/.installed-test
	$(BIN)/ruff check --fix pdpso tests benchmarks examples
	$(BIN)/ruff format pdpso tests benchmarks examples

bench: $(VENV)/.installed-test
	$(BIN)/python -m pip install --quiet -e '.[test,bench]'
	$(BIN)/python benchmarks/bench_simulate.py
	$(BIN)/python benchmarks/bench_tune.py

clean:
	rm -rf $(VENV) results .pytest_cache
