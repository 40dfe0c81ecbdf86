#!/usr/bin/env bash
# Idempotent set-up for the tests: a Python venv at .cache/test-venv (or $EGOPAT3D_TEST_VENV)
# with SINTEF's ur-rtde, the peer RTDE client of the robot crate's fake-controller test.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${EGOPAT3D_TEST_VENV:-.cache/test-venv}"
if [ ! -x "$venv/bin/python" ]; then
  echo "test-setup: making the venv $venv" >&2
  python3 -m venv "$venv"
fi
if ! "$venv/bin/python" -c "import rtde_receive" >/dev/null 2>&1; then
  echo "test-setup: installing ur-rtde into $venv" >&2
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "ur-rtde==1.6.5"
fi
