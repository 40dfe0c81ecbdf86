#!/usr/bin/env python3
"""Dev-only: fixtures of the authors' point-cloud `Baseline` for egopat3d's parity test (not run
by CI, never commits the authors' code).

Run by hand with torch in a venv and a local checkout of the authors' repository
(ai4ce/EgoPAT3Dv2) outside this tree:

    python3 -m venv /work/torch-venv && /work/torch-venv/bin/pip install torch
    /work/torch-venv/bin/python scripts/make-pointconv-fixtures.py /tmp/EgoPAT3Dv2

It imports the authors' `model/baseline.py` (`Baseline.forward`, run as written) and
`utils/pointconv_util.py` (`PointConvDensitySetAbstraction`, FPS, kNN, density, DensityNet,
WeightNet, as written). `pointconvbackbone` hard-codes 1024 channels (`view(B, 1024)`), so the
backbone here is its three set abstractions at reduced widths with its forward; the Sequential
blocks and the LSTM are those of `Baseline.__init__` at width D and G bins (their 1024 and 5120
are literals). The loss is loss.py's `oriloss` (its `generatepred` hard-codes `.cuda()` and 5120
bins, so it is written out here for G bins).

Writes
  crates/model/tests/fixtures/authors_pointconv.pth   {epoch, model_state_dict,
      optimizer_state_dict} of the reduced Baseline with POINTCLOUD_MOTION = True, random weights
      and non-trivial BatchNorm statistics (every BN1d / BN2d, the set abstractions' included);
  crates/model/tests/fixtures/authors_pointconv_io.safetensors   two clips (3 and 2 frames) of
      N points per frame in our layout (xyz [B, T, N, 3], colour [B, T, N, 3] in [0, 1]), motion
      [B, T, 18], targets, lengths, and the reference's eval-mode head scores [B, T, 3, G], decoded
      per-frame positions [B, T, 3], the Ori loss on the eval-mode outputs and on train-mode ones
      (BatchNorm batch statistics, one batch per frame as the reference calls it).

Seeds whose FPS or kNN choices sit within a rounding margin of a tie are skipped, so the
geometry cannot flip between implementations.
"""

import copy
import importlib.machinery
import sys
import types
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

from safetensors_io import write_safetensors

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = ROOT / "crates/model/tests/fixtures"

D = 16  # feature width (1024 in the reference)
G = 64  # bins (5120 in the reference)
B, T, LENGTHS, N = 2, 3, [3, 2], 300
SA1 = dict(npoint=64, nsample=16, mlp=[16, 16, 32], bandwidth=0.1)
SA2 = dict(npoint=16, nsample=8, mlp=[32, 32, 32], bandwidth=0.2)
SA3 = dict(mlp=[32, 32, D], bandwidth=0.4)
THRESHOLD = 0.5
MARGIN = 1e-6  # relative gap a FPS / kNN choice needs to its runner-up


def import_authors(src):
    """The authors' modules; their unused imports (sklearn, torchvision) are stubbed if absent."""
    sys.path.insert(0, str(src))
    for name in ["sklearn", "sklearn.neighbors", "torchvision"]:
        try:
            __import__(name)
        except ImportError:
            module = types.ModuleType(name)
            module.__spec__ = importlib.machinery.ModuleSpec(name, None)
            module.KernelDensity = None
            sys.modules[name] = module
    from model.baseline import Baseline
    import utils.pointconv_util as pc
    return Baseline, pc


def mlp(d_in, d_hidden, d_out):
    return nn.Sequential(nn.Linear(d_in, d_hidden), nn.BatchNorm1d(d_hidden), nn.ReLU(),
                         nn.Linear(d_hidden, d_out))


def build(Baseline, pc):
    """Baseline's fields at width D (as its __init__ builds them at 1024), the authors' forward."""

    class Backbone(nn.Module):
        """pointconvbackbone at reduced widths: its forward with view(B, D)."""

        def __init__(self):
            super().__init__()
            self.sa1 = pc.PointConvDensitySetAbstraction(in_channel=3 + 3, group_all=False, **SA1)
            self.sa2 = pc.PointConvDensitySetAbstraction(
                in_channel=SA1["mlp"][-1] + 3, group_all=False, **SA2)
            self.sa3 = pc.PointConvDensitySetAbstraction(
                npoint=1, nsample=None, in_channel=SA2["mlp"][-1] + 3, group_all=True, **SA3)

        def forward(self, xyz, feat):
            b = xyz.shape[0]
            l1_xyz, l1_points = self.sa1(xyz, feat)
            l2_xyz, l2_points = self.sa2(l1_xyz, l1_points)
            _, l3_points = self.sa3(l2_xyz, l2_points)
            return l3_points.view(b, D)

    model = Baseline.__new__(Baseline)
    nn.Module.__init__(model)
    model.hind = D
    model.backbone = Backbone()
    model.mlp_semantic = mlp(D, D, D)
    model.mlp_geometry = mlp(18, 2 * D, D)
    model.fine = mlp(2 * D, D, D)
    model.temporalnet = nn.LSTM(D, D, 2)
    model.initiala1 = mlp(D, 2 * D, D)
    model.initiala2 = mlp(D, 2 * D, D)
    model.contin1 = mlp(D, 3 * D, D)
    model.contin2 = mlp(D, 3 * D, D)
    for name in ["x", "y", "z"]:
        setattr(model, name, mlp(D, 5 * D, G))
    return model


def randomize(model, seed):
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, (nn.BatchNorm1d, nn.BatchNorm2d)):
                m.weight.uniform_(0.5, 1.5, generator=g)
                m.bias.uniform_(-0.3, 0.3, generator=g)
                m.running_mean.normal_(0.0, 0.2, generator=g)
                m.running_var.uniform_(0.5, 1.5, generator=g)
                m.num_batches_tracked.fill_(1234)
        for name in ["x", "y", "z"]:  # spread the scores so the 0.5 threshold keeps some bins
            head = getattr(model, name)[3]
            head.weight.mul_(4.0)
            head.bias.add_(3.0)


def fps_margin(xyz, npoint):
    """Smallest relative gap between the farthest point and the runner-up over FPS's steps."""
    distance = np.full(len(xyz), 1e10)
    farthest, worst = 0, np.inf
    for _ in range(npoint):
        distance = np.minimum(distance, ((xyz - xyz[farthest]) ** 2).sum(-1))
        order = np.sort(distance)
        if order[-1] > 0:
            worst = min(worst, (order[-1] - order[-2]) / order[-1])
        farthest = int(np.argmax(distance))
    return worst, farthest


def knn_margin(xyz, centres, k):
    """Smallest relative gap between the k-th and (k+1)-th neighbour distance."""
    d = ((centres[:, None, :] - xyz[None, :, :]) ** 2).sum(-1)
    d.sort(axis=1)
    return ((d[:, k] - d[:, k - 1]) / np.maximum(d[:, k], 1e-12)).min()


def geometry_margin(pc, frame):
    """The tightest FPS / kNN choice of one frame's two sampled levels (float64)."""
    xyz = frame
    worst = np.inf
    for level in [SA1, SA2]:
        f, _ = fps_margin(xyz.astype(np.float64), level["npoint"])
        idx = pc.farthest_point_sample(torch.from_numpy(xyz)[None], level["npoint"])[0].numpy()
        centres = xyz[idx]
        k = knn_margin(xyz.astype(np.float64), centres.astype(np.float64), level["nsample"])
        worst = min(worst, f, k)
        xyz = centres
    return worst


def decode(scores):
    """loss.py generatepred: s / max, entries < 0.5 zeroed, weighted mean of linspace(-1, 1, G)."""
    x = scores / scores.max(-1, keepdim=True)[0]
    x = torch.where(x < THRESHOLD, torch.zeros_like(x), x)
    return (x * torch.linspace(-1, 1, scores.shape[-1])).sum(-1) / x.sum(-1)


def oriloss(pred, gt, length):
    """loss.py oriloss: sum over clips and frames of |P - P*|^2 (2 - t / n), over the batch."""
    loss = []
    for i in range(len(length)):
        for t in range(length[i]):
            loss.append(((decode(pred[t][i]) - gt[i][t]) ** 2).sum() * (2 - t / length[i]))
    return sum(loss) / len(length)


def score_margin(scores):
    x = scores / scores.max(-1, keepdim=True)[0]
    return (x - THRESHOLD).abs().min().item()


def attempt(Baseline, pc, seed):
    g = torch.Generator().manual_seed(seed)
    # A scene of a few surfaces 0.3-1.1 m in front of the camera, xyz float32 as stored.
    xyz = torch.rand(B, T, N, 3, generator=g) * torch.tensor([0.8, 0.6, 0.8]) + torch.tensor(
        [-0.4, -0.3, 0.3])
    colour = torch.rand(B, T, N, 3, generator=g)
    motion = torch.randn(B, T, 18, generator=g)
    for i, n in enumerate(LENGTHS):  # padding frames as the loader leaves them
        xyz[i, n:] = 0
        colour[i, n:] = 0
        motion[i, n:] = 0
    target = torch.rand(B, T, 3, generator=g) * torch.tensor([0.6, 0.6, 0.5]) + torch.tensor(
        [-0.3, -0.3, 0.3])
    worst = min(geometry_margin(pc, xyz[i, t].numpy())
                for i, n in enumerate(LENGTHS) for t in range(n))
    if worst < MARGIN:
        return None
    torch.manual_seed(seed)
    model = build(Baseline, pc)
    randomize(model, seed + 1)
    cfg = types.SimpleNamespace(MODEL=types.SimpleNamespace(ARCH=types.SimpleNamespace(
        POINTCLOUD_MOTION=True, POS_ENCODING=None)))
    # The reference's layout: [B, T, C, N] (train_DDP.py transposes the loader's [B, T, N, 6]).
    args = (xyz.transpose(3, 2), colour.transpose(3, 2), motion, torch.tensor(LENGTHS), cfg)
    model.eval()
    with torch.no_grad():
        pred = model(*args)
    scores = torch.stack(pred, 1)  # [B, T, 3, G]
    if min(score_margin(scores[i, :n]) for i, n in enumerate(LENGTHS)) < 1e-4:
        return None
    loss_eval = oriloss(pred, target, LENGTHS)
    # The checkpoint as the eval-mode outputs saw it: a train-mode forward moves the running stats.
    state = copy.deepcopy(model.state_dict())
    model.train()
    with torch.no_grad():
        loss_train = oriloss(model(*args), target, LENGTHS)
    model.load_state_dict(state)
    model.eval()
    return model, {
        "xyz": xyz, "colour": colour, "motion": motion, "target": target,
        "lengths": torch.tensor(LENGTHS, dtype=torch.int64),
        "scores": scores, "decoded": decode(scores),
        "loss_eval": loss_eval.reshape(1), "loss_train": loss_train.reshape(1),
    }, worst


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: make-pointconv-fixtures.py PATH_TO_EgoPAT3Dv2_CHECKOUT")
    Baseline, pc = import_authors(Path(sys.argv[1]).resolve())
    for seed in range(100, 200):
        found = attempt(Baseline, pc, seed)
        if found is None:
            continue
        model, io, worst = found
        optimizer = torch.optim.Adam(model.parameters(), lr=0.005, weight_decay=1e-4)
        torch.save({"epoch": 3, "model_state_dict": model.state_dict(),
                    "optimizer_state_dict": optimizer.state_dict()},
                   FIXTURES / "authors_pointconv.pth")
        write_safetensors(FIXTURES / "authors_pointconv_io.safetensors", io,
                          {"D": str(D), "G": str(G), "seed": str(seed)})
        params = sum(p.numel() for p in model.parameters())
        print(f"seed {seed}: geometry margin {worst:.2e}, {params} parameters, "
              f"loss eval {io['loss_eval'].item():.6f} train {io['loss_train'].item():.6f}")
        return
    sys.exit("no seed in 100..200 kept every choice clear of a tie")


if __name__ == "__main__":
    main()
