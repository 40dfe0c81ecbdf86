"""The PyTorch reference side of `cargo bench -p egopat3d-online`: the authors' online loop on the
same 224x224 frames (PNG files in a folder), timed per frame.

  python bench-online-reference.py model DIR N   # Baseline_RGB (ConvNeXt-Tiny, D=1024, G=5120), torch venv
  python bench-online-reference.py model_bf16 DIR N   # the same under torch.autocast("cpu", dtype=torch.bfloat16)
  python bench-online-reference.py hands DIR N   # mp.solutions.hands, a fresh detector per frame, mediapipe venv

The model step is the authors' test-time forward: backbone, hand MLP, fusion, 2-layer LSTM with the
learned initial state, all six heads (their model computes them all), decoding of x, y, z and the
post-processing arithmetic. MediaPipe runs as their data pipeline does: a new
Hands(static_image_mode=True, max_num_hands=1, min_detection_confidence=0.5) per frame.
Prints one line: `REF <what> ms_per_frame=<median> frames=<n>`.
"""
import os
import statistics
import sys
import time

import numpy as np
from PIL import Image

what, folder, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
files = sorted(f for f in os.listdir(folder) if f.endswith(".png"))[:n]
frames = [np.asarray(Image.open(os.path.join(folder, f)).convert("RGB")) for f in files]
WARMUP = 2


def report(times):
    print(f"REF {what} ms_per_frame={statistics.median(times) * 1e3:.3f} frames={len(times)}")


if what == "hands":
    import mediapipe as mp

    times = []
    for i, frame in enumerate(frames):
        t0 = time.perf_counter()
        with mp.solutions.hands.Hands(static_image_mode=True, max_num_hands=1, min_detection_confidence=0.5) as hands:
            result = hands.process(frame)
        lm = np.zeros(42, np.float32)
        if result.multi_hand_landmarks:
            pts = result.multi_hand_landmarks[0].landmark
            lm = np.array([[p.x, p.x] for p in pts], np.float32).ravel()  # the reference's (x, x)
        if i >= WARMUP:
            times.append(time.perf_counter() - t0)
    report(times)
    sys.exit(0)

import torch

from reference_model import G, Baseline, decode

torch.set_num_threads(os.cpu_count() or 2)


model = Baseline().eval()
grid = torch.linspace(-1, 1, G)
times, state = [], None
# PyTorch's own bf16 (oneDNN; AMX or AVX512-BF16 where the CPU has them) for "model_bf16".
autocast = torch.autocast("cpu", dtype=torch.bfloat16, enabled=what == "model_bf16")
with torch.no_grad(), autocast:
    for i, frame in enumerate(frames):
        t0 = time.perf_counter()
        image = torch.from_numpy(frame.copy()).permute(2, 0, 1).float().unsqueeze(0)  # raw 0..255, as the reference
        heads, state = model.step(image, torch.zeros(1, 42), state)
        x, y, z = (float(decode(h.float(), grid)) for h in heads[:3])
        u, v = (1808.2 * x / z + 1942.3) / 3840, (1807.9 * y / z + 1123.8) / 2160
        if i >= WARMUP:
            times.append(time.perf_counter() - t0)
print(f"[torch {torch.__version__}, {torch.get_num_threads()} threads]", file=sys.stderr)
report(times)
