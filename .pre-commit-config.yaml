# pre-commit hooks (https://pre-commit.com): `pre-commit install` once, then they run on every commit. They use the
# project's own environment (make env), so they need no download: the same ruff as `make test`, pinned in the lock.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff (pyproject.toml)
        entry: .venv/bin/ruff check
        language: system
        types_or: [python, jupyter]
      - id: notebooks-stripped
        name: notebooks stored without outputs
        entry: .venv/bin/python -m flatfoot.cli check-stripped
        language: system
        files: ^notebooks/.*\.ipynb$
