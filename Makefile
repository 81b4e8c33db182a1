# NacreLab: the two quick-start commands are `make run` and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# The locks: every dependency pinned with its hashes, made from pyproject.toml's pins by `make lock`
# (the peer extra stays out); tests/service/test_lock.py checks they agree. One per install:
# LOCK the server extra (API + workers + engine: the Docker image, a worker machine), DEV_LOCK the dev
# extra (server + test tools: `make env`, CI), CLIENT_LOCK the base install alone (the Python client
# and the client commands; tests/service/test_light_install.py), its versions held to LOCK's.
LOCK := requirements.lock
DEV_LOCK := requirements-dev.lock
CLIENT_LOCK := requirements-client.lock

.PHONY: run test validation lint bench env screenshots lock lock-client lock-openapi-client audit secrets

# Create the virtual environment once (re-run when pyproject.toml or the lock changes): the dev extra
# (`nacrelab[dev]`: server, engine and the test tools) at exactly the locked versions, each checked
# against its hash; then the project itself, with no dependency of its own resolution and the locked
# setuptools (no unpinned build environment).
$(BIN)/.installed: pyproject.toml $(DEV_LOCK)
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --require-hashes -r $(DEV_LOCK)
	$(BIN)/pip install -q --no-deps --no-build-isolation -e .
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

# Regenerate the locks after a pin in pyproject.toml changed (LOCK_ARGS=--upgrade: every unpinned
# transitive dependency to its newest release too). The index alone: this machine's pip configuration
# (local wheel folders) is left out, so the hashes are the index's, the same for every platform.
# `--unsafe-package nacrelab` in place of `--allow-unsafe`: the extras name the project itself
# (`nacrelab[engine]`), which pip-compile would pin as `nacrelab @ file:///<this checkout>` (pip-tools
# issue 2002), a line `--require-hashes` refuses; as the one unsafe package it is left as a comment at
# the end (the project is installed after the lock, with --no-deps), and pip and setuptools are pinned
# like any other package, as `--allow-unsafe` pinned them.
LOCK_ARGS ?=
PIP_COMPILE := env -u PIP_FIND_LINKS -u PIP_EXTRA_INDEX_URL -u PIP_INDEX_URL -u PIP_CONSTRAINT \
	PIP_CONFIG_FILE=/dev/null CUSTOM_COMPILE_COMMAND="make lock" $(BIN)/pip-compile -q --generate-hashes \
	--no-allow-unsafe --unsafe-package nacrelab --strip-extras --all-build-deps --no-emit-index-url \
	--no-emit-find-links $(LOCK_ARGS)
lock: env
	$(PIP_COMPILE) --extra server -o $(LOCK) pyproject.toml
	$(PIP_COMPILE) --extra dev -o $(DEV_LOCK) pyproject.toml
	$(LOCK_CLIENT)

# The base install's lock alone (no extra). Constrained by LOCK, so that a package both hold (numpy,
# which pandas needs) is at the version the server runs.
LOCK_CLIENT = $(PIP_COMPILE) -c $(LOCK) -o $(CLIENT_LOCK) pyproject.toml
lock-client: env
	$(LOCK_CLIENT)

# The lock of the generated-client test's own environment (tests/service/test_openapi_client.py):
# openapi-python-client and what the client it writes imports, from tests/service/openapi_client/
# requirements.in. Apart from the project's locks: the generator needs httpx<0.29, the project pins 0.29.
OPENAPI_CLIENT_LOCK := requirements-openapi-client.lock
lock-openapi-client: env
	env -u PIP_FIND_LINKS -u PIP_EXTRA_INDEX_URL -u PIP_INDEX_URL -u PIP_CONSTRAINT PIP_CONFIG_FILE=/dev/null \
	CUSTOM_COMPILE_COMMAND="make lock-openapi-client" $(BIN)/pip-compile -q --generate-hashes --allow-unsafe \
	--strip-extras --no-emit-index-url --no-emit-find-links $(LOCK_ARGS) -o $(OPENAPI_CLIENT_LOCK) \
	tests/service/openapi_client/requirements.in

# Known vulnerabilities of every locked release (pip-audit, then the index's project data; accepted
# findings in .ci/audit-allowlist.txt). Reads the locks only: nothing is installed or resolved.
audit: env
	$(BIN)/python .ci/audit.py $(LOCK) $(DEV_LOCK)

# The docker compose secrets (docs/operations.md, "Lab server"): a random password per file, made once.
secrets:
	mkdir -p secrets && chmod 700 secrets
	for f in postgres_password redis_password; do \
	  test -s secrets/$$f || $(PY) -c 'import secrets; print(secrets.token_hex(32))' > secrets/$$f; \
	  chmod 644 secrets/$$f; done

lint: env
	$(BIN)/ruff check .

bench: env
	$(BIN)/python bench/engine_throughput.py
