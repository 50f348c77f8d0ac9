#!/usr/bin/env bash
# Create .venv/ at the repository root with the pinned development environment and the
# `flatbundle` console command. Safe to run again: it only installs what is missing.
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade "pip>=23.2" >/dev/null 2>&1 || true
.venv/bin/python -m pip install --quiet -e ".[dev]"
echo "flatbundle environment ready: $(pwd)/.venv (command: .venv/bin/flatbundle)"
