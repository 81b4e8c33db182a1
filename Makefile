# NacreLab: the two quick-start commands are `make run` and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: run test validation lint bench env screenshots

# Create the virtual environment once (re-run when pyproject.toml changes).
$(BIN)/.installed: pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev]'
	touch $@

env: $(BIN)/.installed

# Start the whole service (API, one worker, Redis if none answers, dashboard) on this machine.
run: env
	$(BIN)/nacrelab serve

# The full fast test suite (engine, service end to end, browser); fails if any test fails or none ran.
# tests/provision.sh starts (installing if missing) Redis, PostgreSQL and Chromium when none answers.
test: env
	$(BIN)/ruff check .
	bash tests/provision.sh
	$(BIN)/python -m pytest -m "not validation" tests

# Re-take docs/screenshots (the dashboard tests; a plain test run writes its screenshots elsewhere).
screenshots: env
	NACRELAB_SCREENSHOTS=$(CURDIR)/docs/screenshots $(BIN)/python -m pytest -q tests/frontend/test_dashboard.py

# The long physics checks against the paper (minutes to hours).
validation: env
	$(BIN)/python -m pytest -m validation tests

lint: env
	$(BIN)/ruff check .

bench: env
	$(BIN)/python bench/engine_throughput.py
