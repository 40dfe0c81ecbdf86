#!/usr/bin/env python3
"""Dev-only: PyTorch reference fixtures for egopat3d's weight import (not run by CI).

Run by hand with torch + torchvision in a venv:

    python3 -m venv .cache/torch-venv && .cache/torch-venv/bin/pip install torch torchvision
    .cache/torch-venv/bin/python scripts/make-parity-fixtures.py

Writes
  crates/model/tests/fixtures/authors_mini.pth   the authors' checkpoint dict
      {epoch, model_state_dict, optimizer_state_dict} of a reduced Baseline_RGB
      (ConvNeXt of dims 16..128, depths 1,1,1,1 = egopat3d's `convnext_mini`; D = 16; G = 64),
      random weights and BatchNorm running statistics, LOSS = RGB_Ori, WITH_HAND = True;
  crates/model/tests/fixtures/authors_mini_io.safetensors   two padded clips (12 and 9 frames,
      32x32 raw 0..255 pixels), their landmark vectors, hand positions and targets, and the
      reference's outputs: raw head scores (eval mode), decoded per-frame x, y, z, hand, time,
      post-processed x, y, z (METHOD.md defaults and the reference's integer-pixel mode), and
      the training loss (rgbloss) on the eval-mode and on the train-mode (batch statistics)
      outputs;
  .cache/parity/{convnext_tiny,resnet50}.pth + *_io.safetensors   full-size torchvision models
      (weights=None, layer_scale and BatchNorm statistics randomized) with one 224x224 input and
      its 1000-class output, for `cargo run -p egopat3d-model --example torchvision_parity`.

The model follows the authors' model/baseline.py (Baseline_RGB) and loss.py (rgbloss) and the
post-processing of test_DDP.py as METHOD.md writes them, at reduced width.
"""

import os
import sys
from pathlib import Path

import torch
import torch.nn as nn
import torchvision
from torchvision.models.convnext import CNBlockConfig, ConvNeXt

from safetensors_io import write_safetensors

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = ROOT / "crates/model/tests/fixtures"
CACHE = ROOT / ".cache/parity"

D = 16  # feature width (1024 in the paper)
G = 64  # bins (5120 in the reference)
B, T, LENGTHS, SIZE = 2, 12, [12, 9], 32
THRESHOLD = 0.5
FX, FY, CX, CY, W, H = 1808.20276, 1807.94556, 1942.28662, 1123.82178, 3840.0, 2160.0
WARMUP = 10


def mlp(d_in, d_hidden, d_out):
    return nn.Sequential(nn.Linear(d_in, d_hidden), nn.BatchNorm1d(d_hidden), nn.ReLU(),
                         nn.Linear(d_hidden, d_out))


class BaselineRGB(nn.Module):
    """baseline.py's Baseline_RGB with WITH_HAND, LOSS = RGB_Ori, no positional encoding;
    width D, G bins, a reduced torchvision ConvNeXt."""

    def __init__(self):
        super().__init__()
        self.rgb_backbone = ConvNeXt(
            [CNBlockConfig(16, 32, 1), CNBlockConfig(32, 64, 1), CNBlockConfig(64, 128, 1),
             CNBlockConfig(128, None, 1)], stochastic_depth_prob=0.0)
        num_ftrs = self.rgb_backbone.classifier[2].in_features
        self.rgb_backbone.classifier[2] = nn.Linear(int(num_ftrs), D)
        self.temporalnet = nn.LSTM(D, D, 2)
        self.hand = mlp(42, 2 * D, D)
        self.fine = mlp(2 * D, D, D)
        self.initiala1 = mlp(D, 2 * D, D)
        self.initiala2 = mlp(D, 2 * D, D)
        self.contin1 = mlp(D, 3 * D, D)
        self.contin2 = mlp(D, 3 * D, D)
        for name in ["x", "y", "z", "handx", "handy", "time"]:
            setattr(self, name, mlp(D, 5 * D, G))

    def forward(self, img, hand, length):
        predictlist = []
        for s in range(length):
            rgb_feature = self.rgb_backbone(img[:, s].float())
            hand_feature = self.hand(hand[:, s].float())
            feature = self.fine(torch.cat((rgb_feature, hand_feature), -1)).unsqueeze(0)
            if s == 0:
                cinit = torch.cat((self.initiala1(feature.squeeze(0)).unsqueeze(0),
                                   self.initiala2(feature.squeeze(0)).unsqueeze(0)), 0)
                hout = torch.cat((self.contin1(feature.squeeze(0)).unsqueeze(0),
                                  self.contin2(feature.squeeze(0)).unsqueeze(0)), 0)
                output, (hout, cout) = self.temporalnet(feature, (hout, cinit))
            else:
                output, (hout, cout) = self.temporalnet(feature, (hout, cout))
            o = output[-1]
            predictlist.append(torch.stack(
                [self.x(o), self.y(o), self.z(o), self.handx(rgb_feature),
                 self.handy(rgb_feature), self.time(o)], 1))
        return predictlist


def randomize(model):
    """Non-trivial norms, layer scales, running statistics and head scores."""
    g = torch.Generator().manual_seed(7)
    with torch.no_grad():
        for name, m in model.named_modules():
            if isinstance(m, (nn.BatchNorm1d, nn.BatchNorm2d, nn.LayerNorm)):
                m.weight.uniform_(0.5, 1.5, generator=g)
                m.bias.uniform_(-0.3, 0.3, generator=g)
            if isinstance(m, (nn.BatchNorm1d, nn.BatchNorm2d)):
                m.running_mean.normal_(0.0, 0.2, generator=g)
                m.running_var.uniform_(0.5, 1.5, generator=g)
                m.num_batches_tracked.fill_(1234)
        for name, p in model.named_parameters():
            if name.endswith("layer_scale"):
                p.uniform_(0.2, 1.0, generator=g)


def grid(g):
    return torch.linspace(-1, 1, g)


def decode(scores):
    """loss.py rgb_generatepred for one head: s / max, entries < 0.5 zeroed, weighted mean."""
    x = scores / scores.max(-1, keepdim=True)[0]
    x = torch.where(x < THRESHOLD, torch.zeros_like(x), x)
    return (x * grid(scores.shape[-1])).sum(-1) / x.sum(-1)


def rgbloss(pred, gt, hand, length):
    """loss.py rgbloss (train = True): pred is the list of per-frame [B, 6, G] scores."""
    loss = []
    for i in range(len(length)):
        n = length[i]
        for t in range(n):
            v = decode(pred[t][i])
            single = ((v[:3] - gt[i][t]) ** 2).sum()
            single = single + 0.1 * (v[5] - t / n) ** 2
            if hand[i][t][0] != 0 and hand[i][t][1] != 0:
                single = single + 0.1 * ((v[3] - hand[i][t][0]) ** 2 + (v[4] - hand[i][t][1]) ** 2)
            loss.append(25 * (single * (2 - t / n)) / n)
    return sum(loss) / len(length)


def post(points, hands, integer_pixels):
    """test_DDP.py's post-processing as METHOD.md writes it (squared distance, warm-up 10)."""
    out, ma, prev = [], 0.0, None
    for t, ((x, y, z), (hx, hy)) in enumerate(zip(points, hands)):
        u = (x * FX / z + CX) / W
        v = (y * FY / z + CY) / H
        seen = hx != 0 and hy != 0
        if t > 0 and seen and prev is not None:
            d = (hx - prev[0]) ** 2 + (hy - prev[1]) ** 2
            ma = max(ma, d)
            if t >= WARMUP and ma > 0:
                u = u * d / ma + hx * (1 - d / ma)
                v = v * d / ma + hy * (1 - d / ma)
        prev = (hx, hy) if seen else None
        u, v = u * W, v * H
        if integer_pixels:
            u, v = float(int(u)), float(int(v))
            if u >= W:
                u = W
            if u < 0:
                u = 0.0
            if v >= H:
                u = H  # the reference's typo
            if v < 0:
                v = 0.0
        else:
            u, v = min(max(u, 0.0), W), min(max(v, 0.0), H)
        out.append([(u - CX) * z / FX, (v - CY) * z / FY, z])
    return out


def margin(scores):
    x = scores / scores.max(-1, keepdim=True)[0]
    return (x - THRESHOLD).abs().min().item()


def authors_fixture(seed):
    torch.manual_seed(seed)
    model = BaselineRGB()
    randomize(model)
    with torch.no_grad():  # spread the head scores so the 0.5 threshold keeps some bins
        for name in ["x", "y", "z", "handx", "handy", "time"]:
            head = getattr(model, name)[3]
            head.weight.mul_(4.0)
            head.bias.add_(3.0)
    optimizer = torch.optim.SGD(model.parameters(), lr=0.1)
    torch.save({"epoch": 7, "model_state_dict": model.state_dict(),
                "optimizer_state_dict": optimizer.state_dict()}, FIXTURES / "authors_mini.pth")

    g = torch.Generator().manual_seed(11)
    images = torch.randint(0, 256, (B, T, 3, SIZE, SIZE), generator=g).float()
    landmarks = torch.rand(B, T, 42, generator=g)
    for i, n in enumerate(LENGTHS):
        images[i, n:] = 0
        landmarks[i, n:] = 0
    landmarks[0, 3] = 0  # no hand detected
    landmarks[1, 5] = 0
    hand = landmarks[:, :, 10:12].clone()  # landmark 5 (index-finger MCP)
    target = torch.rand(B, T, 3, generator=g) * torch.tensor([0.6, 0.6, 0.5]) + torch.tensor(
        [-0.3, -0.3, 0.3])

    model.eval()
    with torch.no_grad():
        pred = model(images, landmarks, T)
    scores = torch.stack(pred, 1)  # [B, T, 6, G]
    real = [scores[i, :n] for i, n in enumerate(LENGTHS)]
    worst = min(margin(r) for r in real)
    if worst < 1e-4:
        return False  # a bin this close to the threshold could flip on rounding
    decoded = decode(scores)  # [B, T, 6]
    loss_eval = rgbloss(pred, target, hand, LENGTHS)
    model.train()
    with torch.no_grad():
        loss_train = rgbloss(model(images, landmarks, T), target, hand, LENGTHS)

    out = {
        "images": images, "landmarks": landmarks, "hand": hand, "target": target,
        "lengths": torch.tensor(LENGTHS, dtype=torch.int64),
        "scores": scores, "decoded": decoded,
        "loss_eval": loss_eval.reshape(1), "loss_train": loss_train.reshape(1),
    }
    for i, n in enumerate(LENGTHS):
        points = decoded[i, :n, :3].double().tolist()
        hands = hand[i, :n].double().tolist()
        out[f"post_{i}"] = torch.tensor(post(points, hands, False), dtype=torch.float64)
        out[f"post_reference_{i}"] = torch.tensor(post(points, hands, True), dtype=torch.float64)
    write_safetensors(FIXTURES / "authors_mini_io.safetensors", out,
                      {"D": str(D), "G": str(G), "backbone": "convnext_mini"})
    print(f"authors fixture: threshold margin {worst:.2e}, loss eval {loss_eval.item():.6f}, "
          f"train {loss_train.item():.6f} (seed {seed})")
    return True


def torchvision_fixture(name):
    torch.manual_seed(5)
    model = getattr(torchvision.models, name)(weights=None)
    randomize(model)
    model.eval()
    CACHE.mkdir(parents=True, exist_ok=True)
    torch.save(model.state_dict(), CACHE / f"{name}.pth")
    g = torch.Generator().manual_seed(13)
    image = torch.randn(1, 3, 224, 224, generator=g)
    with torch.no_grad():
        output = model(image)
    write_safetensors(CACHE / f"{name}_io.safetensors", {"image": image, "output": output})
    print(f"{name}: {sum(p.numel() for p in model.parameters())} parameters, output std "
          f"{output.std().item():.4f}")


if __name__ == "__main__":
    torch.set_num_threads(2)
    FIXTURES.mkdir(parents=True, exist_ok=True)
    if not any(authors_fixture(seed) for seed in range(3, 40)):
        sys.exit("no seed keeps every head score away from the threshold")
    for name in ["convnext_tiny", "resnet50"]:
        torchvision_fixture(name)
    for p in sorted(FIXTURES.iterdir()):
        print(f"{p.relative_to(ROOT)}: {os.path.getsize(p)} bytes")
