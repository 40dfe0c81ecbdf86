"""The authors' Baseline_RGB (METHOD.md; model/baseline.py layout) at full size, for the PyTorch
reference benches: ConvNeXt-Tiny, D = 1024, G = 5120, hand MLP, fusion MLP, 2-layer LSTM with
the learned initial state, six heads; and the thresholded soft decoding."""
import torch
import torch.nn as nn
import torchvision

D, G = 1024, 5120


def mlp(i, h, o):
    return nn.Sequential(nn.Linear(i, h), nn.BatchNorm1d(h), nn.ReLU(), nn.Linear(h, o))


class Baseline(nn.Module):
    def __init__(self):
        super().__init__()
        self.rgb_backbone = torchvision.models.convnext_tiny()
        self.rgb_backbone.classifier[2] = nn.Linear(768, D)
        self.hand, self.fine = mlp(42, 2 * D, D), mlp(2 * D, D, D)
        self.temporalnet = nn.LSTM(D, D, 2)
        self.initiala1, self.initiala2 = mlp(D, 2 * D, D), mlp(D, 2 * D, D)
        self.contin1, self.contin2 = mlp(D, 3 * D, D), mlp(D, 3 * D, D)
        for name in ["x", "y", "z", "handx", "handy", "time"]:
            setattr(self, name, mlp(D, 5 * D, G))

    def step(self, image, lm, state):
        v = self.rgb_backbone(image)
        u = self.fine(torch.cat([v, self.hand(lm)], 1))
        if state is None:
            state = (torch.stack([self.contin1(u), self.contin2(u)]), torch.stack([self.initiala1(u), self.initiala2(u)]))
        o, state = self.temporalnet(u.unsqueeze(0), state)
        o = o.squeeze(0)
        return [self.x(o), self.y(o), self.z(o), self.handx(v), self.handy(v), self.time(o)], state


def decode(s, grid):
    s = s / s.max(1, keepdim=True).values
    s = s * (s >= 0.5)
    return (s * grid).sum(1) / s.sum(1)
