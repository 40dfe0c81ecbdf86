#!/usr/bin/env bash
# Creates a venv ($EGOPAT3D_TORCH_VENV, default ~/.cache/egopat3d/venv-torch) with PyTorch +
# torchvision from PyPI and prints the variable the throughput bench reads. PyPI's Linux torch
# wheel imports only with its NVIDIA packages installed (about 5 GB in all), even on a CPU.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${EGOPAT3D_TORCH_VENV:-$HOME/.cache/egopat3d/venv-torch}"
python3 -m venv "$VENV"
"$VENV"/bin/python -c "import torch, torchvision" 2>/dev/null || "$VENV"/bin/pip install -q torch torchvision numpy
echo "export EGOPAT3D_TORCH_PYTHON=$VENV/bin/python"
