#!/usr/bin/env bash
# The one install step shared by docker/Dockerfile and CI: create the virtual environment VENV
# (python3.11, else python3; PYTHON=... picks another) if it does not exist, upgrade pip in it,
# and install sotseq from this checkout, with EXTRAS (e.g. "test") if given.
# Usage: scripts/install.sh VENV [EXTRAS]
set -euo pipefail
if [ $# -lt 1 ] || [ $# -gt 2 ]; then
    echo "usage: $0 VENV [EXTRAS]" >&2
    exit 2
fi
venv="$1"
case "$venv" in /*) ;; *) venv="$PWD/$venv" ;; esac   # relative to the caller, not the repo
extras="${2:-}"
cd "$(dirname "$0")/.."
python="${PYTHON:-python3.11}"
command -v "$python" >/dev/null 2>&1 || python=python3
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet ".${extras:+[$extras]}"
