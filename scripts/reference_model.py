"""The authors' Baseline_RGB (METHOD.md; model/baseline.py layout) for the PyTorch reference
benches: ConvNeXt-Tiny, D = 1024, G = 5120, hand MLP, fusion MLP, 2-layer LSTM with the learned
initial state, six heads; or the same network at egopat3d's CPU scale (`--scale cpu`: the
ConvNeXt dims 16-32-64-128 with one block per stage, D = 64, G = 512); and the thresholded soft
decoding."""
import torch
import torch.nn as nn
import torchvision
from torchvision.models.convnext import CNBlockConfig, ConvNeXt

D, G = 1024, 5120

# scale -> (D, G, backbone builder, backbone feature width)
SCALES = {
    "full": (D, G, torchvision.models.convnext_tiny, 768),
    "cpu": (
        64,
        512,
        lambda: ConvNeXt(
            [CNBlockConfig(16, 32, 1), CNBlockConfig(32, 64, 1), CNBlockConfig(64, 128, 1), CNBlockConfig(128, None, 1)],
            stochastic_depth_prob=0.0,
        ),
        128,
    ),
}


def mlp(i, h, o):
    return nn.Sequential(nn.Linear(i, h), nn.BatchNorm1d(h), nn.ReLU(), nn.Linear(h, o))


class Baseline(nn.Module):
    def __init__(self, scale="full"):
        super().__init__()
        d, g, backbone, features = SCALES[scale]
        self.bins = g
        self.rgb_backbone = backbone()
        self.rgb_backbone.classifier[2] = nn.Linear(features, d)
        self.hand, self.fine = mlp(42, 2 * d, d), mlp(2 * d, d, d)
        self.temporalnet = nn.LSTM(d, d, 2)
        self.initiala1, self.initiala2 = mlp(d, 2 * d, d), mlp(d, 2 * d, d)
        self.contin1, self.contin2 = mlp(d, 3 * d, d), mlp(d, 3 * d, d)
        for name in ["x", "y", "z", "handx", "handy", "time"]:
            setattr(self, name, mlp(d, 5 * d, g))
    def step(self, image, lm, state):
        v = self.rgb_backbone(image)
        u = self.fine(torch.cat([v, self.hand(lm)], 1))
        if state is None:
            state = (torch.stack([self.contin1(u), self.contin2(u)]), torch.stack([self.initiala1(u), self.initiala2(u)]))
        o, state = self.temporalnet(u.unsqueeze(0), state)
        o = o.squeeze(0)
        return [self.x(o), self.y(o), self.z(o), self.handx(v), self.handy(v), self.time(o)], state


def decode(s, grid, threshold=0.5):
    s = s / s.max(1, keepdim=True).values
    s = s * (s >= threshold)
    return (s * grid).sum(1) / s.sum(1)
