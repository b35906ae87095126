# DDTV Bench. Everything installs into a local virtual environment (.venv) from pyproject.toml.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install serve test lint check bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

## serve: the product. Until the campaign server lands: run the paper's Table 2 campaign in
## the simulator and print its mu summary.
serve: install
	$(BIN)/ddtv campaign

## test: every test (physics, control, analysis, data, CLI).
test: install
	$(BIN)/python -m pytest

## lint: format check, lint and types.
lint: install
	$(BIN)/ruff format --check .
	$(BIN)/ruff check .
	$(BIN)/mypy

## check: what CI runs: lint, then the tests.
check: lint test

## bench: performance figures (prints them; no pass/fail timing in unit tests).
bench: install
	$(BIN)/python -m bench.run

clean:
	rm -rf $(VENV) .mypy_cache .ruff_cache .pytest_cache
