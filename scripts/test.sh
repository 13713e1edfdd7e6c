#!/usr/bin/env bash
# Install sotseq with its test extras into a virtual environment and run the whole test suite.
# Usage: ./scripts/test.sh [pytest arguments]      (SOTSEQ_VENV=path picks the venv, default .venv)
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${SOTSEQ_VENV:-.venv}"
# The browser test of `sotseq view` screenshots its meshcat page in headless Chromium
# (tests/reports/test_meshcat_view.py, skipped without /usr/bin/chromium). Not in install.sh:
# the Dockerfile shares it, and the service image needs no browser. Empty package lists get
# one `apt-get update`; a failure leaves the test skipped (pytest -ra says so), not CI broken.
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 && [ ! -x /usr/bin/chromium ]; then
    apt-get install -y --no-install-recommends chromium \
        || { apt-get update && apt-get install -y --no-install-recommends chromium; } \
        || echo "warning: chromium not installed; the browser test will be skipped" >&2
fi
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
