#!/usr/bin/env python3
"""Dev-only, called by `cargo bench -p egopat3d-model --bench pointconv`: the authors'
`pointconvbackbone` (their model/baseline.py and utils/pointconv_util.py, imported from a local
checkout) on the points the bench wrote, ms per frame for the inference forward and for a training
step (train-mode forward of 2 frames + backward), as the bench times egopat3d's.

    python bench-pointconv-torch.py EgoPAT3Dv2_CHECKOUT POINTS_FILE N
"""

import importlib.machinery
import sys
import time
import types

import numpy as np
import torch


def main():
    src, points_file, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
    sys.path.insert(0, src)
    for name in ["sklearn", "sklearn.neighbors", "torchvision"]:
        try:
            __import__(name)
        except ImportError:
            module = types.ModuleType(name)
            module.__spec__ = importlib.machinery.ModuleSpec(name, None)
            module.KernelDensity = None
            sys.modules[name] = module
    from model.baseline import pointconvbackbone

    values = np.fromfile(points_file, dtype="<f4")
    xyz = torch.from_numpy(values[: n * 3].reshape(1, n, 3).copy()).transpose(2, 1)
    colour = torch.from_numpy(values[n * 3:].reshape(1, n, 3).copy()).transpose(2, 1)
    net = pointconvbackbone()

    def median_ms(warmup, iters, f):
        for _ in range(warmup):
            f()
        times = []
        for _ in range(iters):
            start = time.perf_counter()
            f()
            times.append((time.perf_counter() - start) * 1e3)
        return sorted(times)[len(times) // 2]

    net.eval()
    with torch.no_grad():
        ms = median_ms(1, 5, lambda: net(xyz, colour))
    print(f"PyTorch {torch.__version__} ({torch.get_num_threads()} threads) forward:{ms:>16.2f} ms/frame")
    net.train()
    xyz2, colour2 = xyz.repeat(2, 1, 1), colour.repeat(2, 1, 1)
    xyz2[1] = xyz2[1].flip(-1)  # a second frame: the same points in another order
    colour2[1] = colour2[1].flip(-1)
    ms = median_ms(1, 3, lambda: net(xyz2, colour2).sum().backward())
    print(f"PyTorch training step (fwd + bwd, 2 frames):{ms / 2:>10.2f} ms/frame")


if __name__ == "__main__":
    main()
