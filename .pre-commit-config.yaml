# pre-commit install  (once per clone; `pip install -e ".[dev]"` brings pre-commit, ruff and mypy)
# The hooks run the tools installed in the environment (language: system), the same versions .ci/run uses,
# so a commit is checked exactly as CI checks it. Configuration: pyproject.toml ([tool.ruff], [tool.mypy]).
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format
        entry: ruff format --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy
        entry: mypy
        language: system
        types_or: [python, pyi]
        pass_filenames: false  # mypy checks the files [tool.mypy] names, not only the changed ones
        require_serial: true
