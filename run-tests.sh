#!/usr/bin/env bash
# One command: set up everything the test suite needs on a fresh Debian machine and run it all
# (ruff, the physics and engine tests, the headless lab tests and the real browser test).
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
VENV=${VENV:-.venv}

# Debian's Chromium drives the browser test (a Playwright browser download is not used).
if [ ! -x /usr/bin/chromium ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium >/dev/null
fi

[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
"$VENV/bin/python" -m pip install -q --upgrade pip
# a plain (non-editable) install: the tests use the package as a user gets it
"$VENV/bin/python" -m pip install -q --force-reinstall --no-deps . 
"$VENV/bin/python" -m pip install -q ".[test]"

"$VENV/bin/ruff" check .
"$VENV/bin/pytest" -q "$@"
