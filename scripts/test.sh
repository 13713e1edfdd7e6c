#!/usr/bin/env bash
# Install sotseq with its test extras into a virtual environment and run the whole test suite.
# Usage: ./scripts/test.sh [pytest arguments]      (SOTSEQ_VENV=path picks the venv, default .venv)
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${SOTSEQ_VENV:-.venv}"
scripts/install.sh "$venv" test  # the install step docker/Dockerfile runs, plus test extras
venv="$(cd "$venv" && pwd)"
echo "== ruff"
"$venv/bin/ruff" check .
"$venv/bin/ruff" format --check sotseq service tests benchmarks
echo "== mypy"
"$venv/bin/mypy"
echo "== pytest"
# The installed package is what runs (pytest, not python -m pytest, keeps the repo off sys.path).
cd tests && exec "$venv/bin/pytest" -c ../pyproject.toml --rootdir .. "$@"
