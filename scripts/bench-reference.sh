#!/usr/bin/env bash
# Creates a venv ($EGOPAT3D_TORCH_VENV, default ~/.cache/egopat3d/venv-torch) with CPU PyTorch + torchvision from PyPI (torch's wheel is ~540 MB; its CUDA
# dependencies are skipped with --no-deps) and prints the variable the throughput bench reads.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${EGOPAT3D_TORCH_VENV:-$HOME/.cache/egopat3d/venv-torch}"
python3 -m venv "$VENV"
"$VENV"/bin/pip install -q --no-deps torch torchvision
"$VENV"/bin/pip install -q numpy pillow filelock typing-extensions sympy networkx jinja2 fsspec
echo "export EGOPAT3D_TORCH_PYTHON=$VENV/bin/python"
