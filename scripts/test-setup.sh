#!/usr/bin/env bash
# Idempotent set-up for the tests: Debian's Open MPI (and libclang, which the `mpi` crate's
# bindings are generated with) for the 2-rank training test, Debian's ffmpeg for `predict --video`,
# Debian's chromium (headless) for the test of serve's browser page, and a Python venv at
# .cache/test-venv (or $EGOPAT3D_TEST_VENV) with SINTEF's ur-rtde, the peer RTDE client of the
# robot crate's fake-controller test, websockets, which runs the Python example client of
# `egopat3d serve` and the Foxglove peer, and Foxglove's mcap, the independent reader of the
# recordings.
set -euo pipefail
cd "$(dirname "$0")/.."

need_apt=()
for package in openmpi-bin libopenmpi-dev libclang-dev ffmpeg chromium; do
  dpkg -s "$package" >/dev/null 2>&1 || need_apt+=("$package")
done
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "test-setup: installing ${need_apt[*]} with apt-get" >&2
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi
venv="${EGOPAT3D_TEST_VENV:-.cache/test-venv}"
if [ ! -x "$venv/bin/python" ]; then
  echo "test-setup: making the venv $venv" >&2
  python3 -m venv "$venv"
fi
if ! "$venv/bin/python" -c "import rtde_receive" >/dev/null 2>&1; then
  echo "test-setup: installing ur-rtde into $venv" >&2
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "ur-rtde==1.6.5"
fi
if ! "$venv/bin/python" -c "import websockets" >/dev/null 2>&1; then
  echo "test-setup: installing websockets into $venv" >&2
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "websockets==15.0.1"
fi
if ! "$venv/bin/python" -c "import mcap" >/dev/null 2>&1; then
  echo "test-setup: installing mcap into $venv" >&2
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "mcap==1.6.0"
fi
