"""The safetensors layout by hand (u64 header length, JSON header, raw little-endian data), so
the dev scripts need no `safetensors` package: torch tensors out, numpy-backed torch tensors in."""
import json
import struct

import numpy as np
import torch

DTYPES = {torch.float32: "F32", torch.float64: "F64", torch.int64: "I64"}
NUMPY = {"F32": np.float32, "F64": np.float64, "I64": np.int64}


def write_safetensors(path, tensors, metadata=None):
    """Writes {name: tensor} (f32, f64 or i64) and an optional {str: str} metadata."""
    header, blobs, offset = {}, [], 0
    for name, t in tensors.items():
        t = t.detach().contiguous()
        data = t.numpy().tobytes()
        header[name] = {"dtype": DTYPES[t.dtype], "shape": list(t.shape),
                        "data_offsets": [offset, offset + len(data)]}
        blobs.append(data)
        offset += len(data)
    if metadata:
        header["__metadata__"] = metadata
    text = json.dumps(header).encode()
    text += b" " * ((8 - len(text) % 8) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)))
        f.write(text)
        for blob in blobs:
            f.write(blob)


def read_safetensors(path):
    """Reads {name: tensor} (f32, f64 or i64) from a safetensors file."""
    with open(path, "rb") as f:
        (size,) = struct.unpack("<Q", f.read(8))
        header = json.loads(f.read(size))
        data = f.read()
    out = {}
    for name, entry in header.items():
        if name == "__metadata__":
            continue
        if entry["dtype"] not in NUMPY:
            raise ValueError(f"{path}: {name} has dtype {entry['dtype']}, expected one of {sorted(NUMPY)}")
        start, end = entry["data_offsets"]
        array = np.frombuffer(data[start:end], dtype=NUMPY[entry["dtype"]]).reshape(entry["shape"])
        out[name] = torch.from_numpy(array.copy())
    return out
