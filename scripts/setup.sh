#!/usr/bin/env bash
# Idempotent set-up for egopat3d on a fresh Debian machine: system libraries, fonts, MediaPipe models.
# Safe to run again: it installs only what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

need_apt=()
dpkg -s libhdf5-dev >/dev/null 2>&1 || need_apt+=(libhdf5-dev)
dpkg -s pkg-config >/dev/null 2>&1 || need_apt+=(pkg-config)
dpkg -s fonts-dejavu-core >/dev/null 2>&1 || need_apt+=(fonts-dejavu-core)
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "setup: installing ${need_apt[*]} with apt-get" >&2
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi

# MediaPipe's own .tflite models (Apache-2.0), from the mediapipe==0.10.21 wheel; never committed.
if [ -x scripts/fetch-mediapipe-models.sh ]; then
  scripts/fetch-mediapipe-models.sh
fi
