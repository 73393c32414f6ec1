#!/usr/bin/env python3
"""Halves a weights file (VGG16's, a LightGlue's) for the trip to the GPU machine, and
restores it there.

A device call carries at most 64 MiB, and tools/fetch_vgg16.sh's float32 .ntf alone is 59 MB.
  pack   IN.ntf OUT.npz   every float32 tensor as float16 in a numpy archive (VGG16: 29 MB)
  unpack IN.npz OUT.ntf   back to a float32 .ntf for models.vgg.weights
The round trip rounds each weight to float16 (relative error below 5e-4, far below what a
training step changes; the loss network's features move by as little). It needs numpy, and
torch for writing the .ntf (both on the GPU machine; Debian's /usr/bin/python3 here).
"""

import os
import struct
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from convert_vgg16 import END, MAGIC, write_ntf  # noqa: E402

CODES = {1: "<f4", 2: "<f8", 3: "<i8"}


def read_ntf(path):
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != MAGIC or data[-8:] != END:
        sys.exit(f"{path}: not a Noctua tensor file")
    (count,) = struct.unpack_from("<I", data, 8)
    pos, out = 12, {}
    for _ in range(count):
        (n,) = struct.unpack_from("<I", data, pos)
        name = data[pos + 4:pos + 4 + n].decode()
        pos += 4 + n
        code, dim = struct.unpack_from("<BB", data, pos)
        pos += 2
        shape = struct.unpack_from(f"<{dim}q", data, pos)
        pos += 8 * dim
        dt = np.dtype(CODES[code])
        size = int(np.prod(shape)) * dt.itemsize
        out[name] = np.frombuffer(data, dtype=dt, count=int(np.prod(shape)), offset=pos).reshape(shape)
        pos += size
    return out


def main():
    if len(sys.argv) != 4 or sys.argv[1] not in ("pack", "unpack"):
        sys.exit(__doc__)
    verb, src, dst = sys.argv[1:]
    if verb == "pack":
        tensors = read_ntf(src)
        np.savez(dst, **{k: v.astype(np.float16) if v.dtype == np.float32 else v
                         for k, v in tensors.items()})
    else:
        import torch

        with np.load(src, allow_pickle=False) as z:  # z.files: the packed file's order
            write_ntf(dst, [(k, torch.from_numpy(z[k].astype(np.float32) if z[k].dtype ==
                                                 np.float16 else z[k])) for k in z.files])
    print(f"{verb}: {src} -> {dst}", file=sys.stderr)


if __name__ == "__main__":
    main()
