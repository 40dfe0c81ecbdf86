"""The authors' network (reference_model.py) on egopat3d's inputs, in f32 and under PyTorch's own
bf16 (`torch.autocast("cpu", dtype=torch.bfloat16)`), for the precision bench
(crates/train/benches/precision.rs): argv = weights.safetensors (`egopat3d weights export`
keys) inputs.safetensors (`frames.{i}` [T, 3, S, S], `landmarks.{i}` [T, 42] per clip) out.safetensors
scale (full | cpu) threshold. Writes `f32.{i}` and `bf16.{i}`: clip i's decoded x y z, [T, 3]."""
import sys
import time

import torch

from reference_model import Baseline, decode
from safetensors_io import read_safetensors, write_safetensors

weights, inputs, out, scale, threshold = sys.argv[1:6]
threshold = float(threshold)
torch.set_num_threads(torch.get_num_threads())
model = Baseline(scale)
model.load_state_dict(read_safetensors(weights), strict=True)
model.eval()
grid = torch.linspace(-1, 1, model.bins)
clips = read_safetensors(inputs)
count = sum(1 for k in clips if k.startswith("frames."))
print(f"[torch {torch.__version__}] {scale} scale, {count} clips, threads {torch.get_num_threads()}", flush=True)
result = {}
for precision, dtype in [("f32", None), ("bf16", torch.bfloat16)]:
    started, frames = time.perf_counter(), 0
    with torch.no_grad(), torch.autocast("cpu", dtype=dtype or torch.bfloat16, enabled=dtype is not None):
        for i in range(count):
            images, lms = clips[f"frames.{i}"], clips[f"landmarks.{i}"]
            state, points = None, []
            for t in range(images.shape[0]):
                scores, state = model.step(images[t : t + 1], lms[t : t + 1], state)
                points.append(torch.stack([decode(s.float(), grid, threshold) for s in scores[:3]], 1))
            result[f"{precision}.{i}"] = torch.cat(points, 0).float()
            frames += images.shape[0]
    seconds = time.perf_counter() - started
    print(f"[torch] {precision}: {frames} frames in {seconds:.1f} s ({frames / seconds:.1f} frames/s)", flush=True)
write_safetensors(out, result)
