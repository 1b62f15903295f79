#!/usr/bin/env bash
# Create .venv (if missing) and install dpkit with its test tools.
# torch==2.13.0 first: on these machines it is a CPU build that lies on disk;
# the project's own torch requirement is a range that 2.13.0 satisfies.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
. .venv/bin/activate
python -m pip install -q --upgrade pip
python -m pip install -q "torch==2.13.0"
python -m pip install -q -e ".[test]"
