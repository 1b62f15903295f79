#!/usr/bin/env bash
# Set up (scripts/setup.sh) and run the main job: dpkit quickstart on its small default.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
dpkit quickstart "$@"
