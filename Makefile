# DDTV Bench. Everything installs into a local virtual environment (.venv) from pyproject.toml.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install browser serve test screenshots lint check bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	PYTHONWARNINGS=ignore::UserWarning $(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

## browser: Debian's chromium for the console's browser tests (Playwright drives it; it never
## downloads a browser of its own).
browser:
	@[ -x /usr/bin/chromium ] || { echo "installing chromium (apt)"; \
	  $(if $(filter 0,$(shell id -u)),,sudo) apt-get install -y -q chromium >/dev/null || \
	  { $(if $(filter 0,$(shell id -u)),,sudo) apt-get update -q >/dev/null && \
	    $(if $(filter 0,$(shell id -u)),,sudo) apt-get install -y -q chromium >/dev/null; }; }

## serve: the product: migrate, seed, and serve on 127.0.0.1:8000 (SQLite in ./data) with one
## local simulated bench worker; prints the first sign-in link. Ctrl-C stops both.
serve: install
	$(BIN)/ddtv serve --host 127.0.0.1 --port 8000 --data-dir data --local-bench sim-1

## test: every test (physics, control, analysis, data, CLI, server on SQLite and PostgreSQL,
## the console in a real browser).
test: install browser
	$(BIN)/python -m pytest

## screenshots: the console's pictures the docs show (tests/e2e/screenshots/), from the
## browser tests; `make test` writes its own to the ignored .test-artifacts/.
screenshots: install browser
	DDTV_SCREENSHOTS=tests/e2e/screenshots $(BIN)/python -m pytest tests/e2e

## lint: format check, lint, types, the import layers (pyproject.toml, [tool.importlinter]),
## the sizes (tools/check_sizes.py: files <= 500 lines, controller/rt functions <= 60), and
## the commit messages since tools/check_commits.py's base (subjects <= 72 characters, a body).
lint: install
	$(BIN)/ruff format --check .
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/lint-imports
	$(BIN)/python tools/check_sizes.py
	$(BIN)/python tools/check_commits.py

## check: what CI runs: lint, then the tests.
check: lint test

## bench: performance figures (prints them; no pass/fail timing in unit tests).
bench: install
	$(BIN)/python -m bench.run

clean:
	rm -rf $(VENV) .mypy_cache .ruff_cache .pytest_cache .import_linter_cache .grimp_cache
