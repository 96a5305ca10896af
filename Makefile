PY ?= python3.11
VENV ?= .venv

.PHONY: venv dev test lint lock bench

venv:
	$(PY) -m venv $(VENV)
	$(VENV)/bin/pip install -q -r requirements.lock
	$(VENV)/bin/pip install -q --no-deps -e .

dev:
	$(PY) -m venv $(VENV)
	$(VENV)/bin/pip install -q -r requirements-dev.lock
	$(VENV)/bin/pip install -q --no-deps -e .

test: dev
	$(VENV)/bin/python -m pytest -q

lint:
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy  # strict on planners/ and controllers/ ([tool.mypy] in pyproject.toml)

# Regenerate the pinned lock files from pyproject.toml.
lock:
	$(VENV)/bin/uv pip compile pyproject.toml -o requirements.lock --python-version 3.11 -q
	$(VENV)/bin/uv pip compile pyproject.toml --extra dev --extra postgres -o requirements-dev.lock --python-version 3.11 -q
