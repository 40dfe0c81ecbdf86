#!/usr/bin/env bash
# The GPU check (#12), for a machine with an NVIDIA GPU, in one run of a few minutes:
#   1. Vulkan on the GPU: NVIDIA's ICD from the driver; the Vulkan loader from $EGOPAT3D_VULKAN_LIB
#      (a folder holding libvulkan.so.1, e.g. one `prepare` filled) when the machine lacks it;
#   2. the flex-vs-GPU parity tests on the GPU: training and testing (crates/train/src/gpu_tests.rs),
#      the streaming engine and a device index that is not there (egopat3d-runtime's lib tests);
#   3. full-size training throughput (ConvNeXt-Tiny, D 1024, G 5120, batch 8 x 25-frame clips)
#      and streaming inference on the GPU, beside PyTorch CUDA in the same run when the machine's
#      Python imports a CUDA torch (EGOPAT3D_TORCH_PYTHON, default python3).
# Usage:
#   bash scripts/gpu-check.sh                  builds with cargo here (needs the crates), then runs
#   bash scripts/gpu-check.sh prepare DIR      builds the two binaries here and copies them, and
#                                              the Vulkan loader, into DIR (for a machine that
#                                              cannot build: carry DIR there)
#   EGOPAT3D_PREBUILT=DIR bash scripts/gpu-check.sh   runs what `prepare` put in DIR
set -euo pipefail
cd "$(dirname "$0")/.."

built() { # the executable of a cargo target, built: $1 = cargo test/bench flags
  cargo "$@" --no-run --message-format=json 2>/dev/null |
    python3 -c 'import json,sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable"):
        print(m["executable"])' | tail -1
}

if [ "${1:-}" = "prepare" ]; then
  out="${2:?usage: gpu-check.sh prepare DIR}"
  mkdir -p "$out"
  cp "$(built test -p egopat3d-train --lib --features egopat3d-train/wgpu)" "$out/gpu_parity"
  cp "$(built test -p egopat3d-runtime --lib --features egopat3d-runtime/wgpu)" "$out/gpu_stream"
  cp "$(built bench --features egopat3d-train/wgpu -p egopat3d-train --bench throughput)" "$out/throughput"
  strip "$out/gpu_parity" "$out/gpu_stream" "$out/throughput"
  loader="$(ldconfig -p | awk '/libvulkan.so.1 /{print $NF; exit}')"
  [ -n "$loader" ] && cp -L "$loader" "$out/libvulkan.so.1"
  du -sh "$out"
  exit 0
fi

# 1. Vulkan.
if [ -n "${EGOPAT3D_VULKAN_LIB:-}" ]; then
  export LD_LIBRARY_PATH="$EGOPAT3D_VULKAN_LIB${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
fi
if [ -z "${VK_DRIVER_FILES:-}" ]; then
  for icd in /usr/share/vulkan/icd.d/nvidia_icd.json /etc/vulkan/icd.d/nvidia_icd.json; do
    [ -f "$icd" ] && export VK_DRIVER_FILES="$icd" && break
  done
fi
if [ -z "${VK_DRIVER_FILES:-}" ]; then
  # The driver's Vulkan library without its manifest: write one.
  glx="$(ldconfig -p | awk '/libGLX_nvidia.so.0 /{print $NF; exit}')"
  if [ -n "$glx" ]; then
    api="$(nvidia-smi --query-gpu=driver_version --format=csv,noheader 2>/dev/null | head -1)"
    mkdir -p .cache/gpu-check
    printf '{"file_format_version":"1.0.0","ICD":{"library_path":"%s","api_version":"1.3.0"}}\n' \
      "$glx" >.cache/gpu-check/nvidia_icd.json
    export VK_DRIVER_FILES="$PWD/.cache/gpu-check/nvidia_icd.json"
    echo "gpu-check: wrote a Vulkan manifest for $glx (driver $api)"
  else
    echo "gpu-check: no NVIDIA Vulkan driver found (nvidia_icd.json or libGLX_nvidia.so.0)" >&2
    exit 1
  fi
fi
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader || true
echo "gpu-check: VK_DRIVER_FILES=$VK_DRIVER_FILES"

# 2. Parity on the GPU.
export EGOPAT3D_TEST_GPU="${EGOPAT3D_TEST_GPU:-wgpu:0}" BURN_DEVICE=flex
if [ -n "${EGOPAT3D_PREBUILT:-}" ]; then
  parity="$EGOPAT3D_PREBUILT/gpu_parity"
  stream="$EGOPAT3D_PREBUILT/gpu_stream"
  throughput="$EGOPAT3D_PREBUILT/throughput"
else
  parity="$(built test -p egopat3d-train --lib --features egopat3d-train/wgpu)"
  stream="$(built test -p egopat3d-runtime --lib --features egopat3d-runtime/wgpu)"
  throughput="$(built bench --features egopat3d-train/wgpu -p egopat3d-train --bench throughput)"
fi
"$parity" gpu_tests --nocapture
"$stream" device:: inference:: --nocapture

# 3. Throughput beside PyTorch CUDA.
python="${EGOPAT3D_TORCH_PYTHON:-python3}"
if "$python" -c 'import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)' 2>/dev/null; then
  export EGOPAT3D_TORCH_PYTHON="$python" BENCH_TORCH_DEVICE=cuda
else
  echo "gpu-check: $python has no CUDA torch; the PyTorch column is skipped"
  unset EGOPAT3D_TORCH_PYTHON
fi
BENCH_DEVICES="$EGOPAT3D_TEST_GPU" BENCH_FRAMES="${BENCH_FRAMES:-25}" BENCH_STEPS=3 BENCH_INFER=50 \
  timeout 420 "$throughput"
