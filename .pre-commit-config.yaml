# pre-commit install: ruff and the type check before each commit, from the project's own
# venv (.venv, the README's set-up), so that the versions are the ones CI lints with.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types: [python]
      - id: mypy
        name: mypy (.ci/typecheck)
        entry: bash -c 'PATH="$PWD/.venv/bin:$PATH" exec .ci/typecheck'
        language: system
        pass_filenames: false
        types: [python]
