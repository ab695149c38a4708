#!/usr/bin/env bash
# One command: set up haptic-lab in .venv (first time only) and start the lab on
# http://127.0.0.1:8080 . Extra arguments go to `haptic-lab serve` (e.g. a preset, --port).
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
VENV=${VENV:-.venv}
[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
if ! "$VENV/bin/python" -c "import haptic_model, app" 2>/dev/null; then
  "$VENV/bin/python" -m pip install -q --upgrade pip
  "$VENV/bin/python" -m pip install -q -e .
fi
exec "$VENV/bin/haptic-lab" serve "$@"
