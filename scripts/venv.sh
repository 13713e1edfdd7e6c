# Sourced by run.sh and test.sh: create the virtual environment (SOTSEQ_VENV, default .venv)
# with Python 3.11 if it does not exist, and upgrade pip in it. Sets $venv.
venv="${SOTSEQ_VENV:-.venv}"
python="${PYTHON:-python3.11}"
command -v "$python" >/dev/null 2>&1 || python=python3
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
venv="$(cd "$venv" && pwd)"
"$venv/bin/python" -m pip install --quiet --upgrade pip
