PY ?= python3.11
VENV ?= .venv

# present only in the dev venv (requirements-dev.lock): what test, fast and lint need
DEV := $(VENV)/bin/pytest

.PHONY: venv dev test fast lint lock bench

venv:
	$(PY) -m venv $(VENV)
	$(VENV)/bin/pip install -q -r requirements.lock
	$(VENV)/bin/pip install -q --no-deps -e .

dev:
	$(PY) -m venv $(VENV)
	$(VENV)/bin/pip install -q -r requirements-dev.lock
	$(VENV)/bin/pip install -q --no-deps -e .

# The dev venv where there is none. An existing one is used as it is: `make dev` rebuilds
# it (after requirements-dev.lock changed), test, fast and lint never do.
$(DEV):
	$(MAKE) dev

# Every tier (the README's test command; its PostgreSQL cases skip without a server)
test: | $(DEV)
	$(VENV)/bin/python -m pytest -q

# The fast loop: Level 1 and Level 0 alone and the engine (the tiers of tests/conftest.py)
fast: | $(DEV)
	$(VENV)/bin/python -m pytest -q -m "unit or engine"

lint: | $(DEV)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy  # strict on app/, sim/, planners/, controllers/ ([tool.mypy] in pyproject.toml)

# Regenerate the pinned lock files from pyproject.toml.
lock:
	$(VENV)/bin/uv pip compile pyproject.toml -o requirements.lock --python-version 3.11 -q
	$(VENV)/bin/uv pip compile pyproject.toml --extra dev --extra postgres -o requirements-dev.lock --python-version 3.11 -q
