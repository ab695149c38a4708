#!/usr/bin/env bash
# One command: set up everything the test suite needs on a fresh Debian machine and run it all
# (ruff, mypy, the fast tier, the slow tier and the real browser tests). Extra arguments go to
# pytest (e.g. ./run-tests.sh tests/test_device.py, or -m "not slow" for a quick pass).
#
# The tests get their own environment, .venv-test, with a plain (non-editable) install of the
# checkout: the tests use the package as a user gets it. run-lab.sh's .venv is never touched.
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
VENV=${TEST_VENV:-.venv-test}

# Debian's Chromium drives the browser tests (a Playwright browser download is not used).
if [ ! -x /usr/bin/chromium ]; then
  echo "==> installing Debian's chromium (browser tests)"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium >/dev/null
fi

if [ ! -x "$VENV/bin/python" ]; then
  echo "==> creating $VENV"
  "$PY" -m venv "$VENV"
  "$VENV/bin/python" -m pip install -q --upgrade pip
fi
echo "==> installing haptic-lab and the test tools into $VENV"
"$VENV/bin/python" -m pip install -q ".[test]"
"$VENV/bin/python" -m pip install -q --force-reinstall --no-deps .

echo "==> compiling the 1 kHz kernels (cached; the first time takes a minute)"
"$VENV/bin/haptic-lab" compile

echo "==> ruff format --check, ruff check, mypy haptic_model app"
"$VENV/bin/ruff" format --check .
"$VENV/bin/ruff" check .
"$VENV/bin/mypy" haptic_model app

echo "==> pytest (every tier: fast, slow, browser)"
if [ "$#" -eq 0 ]; then
  set -- -m ""
fi
exec "$VENV/bin/pytest" -q -p no:cacheprovider "$@"
