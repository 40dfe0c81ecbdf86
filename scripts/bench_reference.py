"""PyTorch reference of the EgoPAT3Dv2 network (METHOD.md, the authors' Baseline_RGB layout),
timed on the shapes the Rust bench uses: argv = batch frames steps infer size [device: cpu|cuda]
[scale: full|cpu]."""
import statistics
import sys
import time

import torch

from reference_model import Baseline, decode

batch, frames, steps, infer, size = map(int, sys.argv[1:6])
dev = torch.device(sys.argv[6] if len(sys.argv) > 6 else "cpu")
scale = sys.argv[7] if len(sys.argv) > 7 else "full"
torch.set_num_threads(torch.get_num_threads())


def sync():
    if dev.type == "cuda":
        torch.cuda.synchronize()


model = Baseline(scale).to(dev)
print(f"[torch {torch.__version__}] {dev}, {scale} scale, threads {torch.get_num_threads()}, parameters {sum(p.numel() for p in model.parameters()):,}")
grid = torch.linspace(-1, 1, model.bins, device=dev)
opt = torch.optim.Adam(model.parameters(), lr=1e-4, weight_decay=1e-5)
times = []
for step in range(steps + 1):
    images = torch.randn(batch, frames, 3, size, size, device=dev)
    lms = torch.rand(batch, frames, 42, device=dev)
    gt = torch.rand(batch, frames, 3, device=dev) - 0.5
    hand = torch.rand(batch, frames, 2, device=dev) * 0.8 + 0.1
    sync()
    t0 = time.perf_counter()
    state, loss = None, 0
    for t in range(frames):
        out, state = model.step(images[:, t], lms[:, t], state)
        # METHOD.md's full loss, as egopat3d's bench trains it: position, then 0.1 x time and
        # 0.1 x hand position (seen where both coordinates are non-zero) through all six heads.
        p = torch.stack([decode(s, grid) for s in out[:3]], 1)
        h = torch.stack([decode(s, grid) for s in out[3:5]], 1)
        seen = ((hand[:, t, 0] != 0) & (hand[:, t, 1] != 0)).float()
        frame = (((p - gt[:, t]) ** 2).sum(1)
                 + 0.1 * (decode(out[5], grid) - t / frames) ** 2
                 + 0.1 * seen * ((h - hand[:, t]) ** 2).sum(1))
        loss = loss + (25 / frames) * (2 - t / frames) * frame.mean()
    opt.zero_grad()
    loss.backward()
    opt.step()
    sync()
    if step > 0:
        times.append(time.perf_counter() - t0)
s = statistics.median(times)
print(f"[torch] training, batch {batch} x {frames} frames: {s:.3f} s/step = {batch / s:.3f} clips/s; "
      f"extrapolated to 25-frame clips: {batch / s * frames / 25:.4f} clips/s")
model.eval()
times = []
with torch.no_grad():
    state = None
    for t in range(infer + 1):
        image, lm = torch.randn(1, 3, size, size, device=dev), torch.rand(1, 42, device=dev)
        sync()
        t0 = time.perf_counter()
        v = model.rgb_backbone(image)
        u = model.fine(torch.cat([v, model.hand(lm)], 1))
        if state is None:
            state = (torch.stack([model.contin1(u), model.contin2(u)]), torch.stack([model.initiala1(u), model.initiala2(u)]))
        o, state = model.temporalnet(u.unsqueeze(0), state)
        p = [decode(h(o.squeeze(0)), grid).cpu() for h in (model.x, model.y, model.z)]
        if t > 0:
            times.append(time.perf_counter() - t0)
s = statistics.median(times)
print(f"[torch] inference, streaming batch 1: {s * 1e3:.1f} ms/frame = {1 / s:.2f} frames/s")
