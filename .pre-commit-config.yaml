# The checks of `make lint` and .ci/run before every commit: `pre-commit install` once
# (pre-commit itself: `pip install pre-commit` or `pipx install pre-commit`). Local hooks
# with the project's own venv tools (`make dev` builds .venv from requirements-dev.lock),
# `language: system`: pre-commit downloads nothing, and the versions are the lock file's.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
      # the whole configured set ([tool.mypy] files in pyproject.toml), as CI checks it: a
      # change in one module can break the types of another
      - id: mypy
        name: mypy --strict
        entry: .venv/bin/mypy
        language: system
        types_or: [python, pyi]
        pass_filenames: false
