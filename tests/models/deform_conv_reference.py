#!/usr/bin/env python3
"""Reference outputs of torchvision.ops.deform_conv2d (Debian's python3-torchvision) for the
C++ test of core/models/deform_conv.h (tests/models/deform_conv_test.cc):

  /usr/bin/python3 tests/models/deform_conv_reference.py --out ref.ntf

Seeded random inputs, weights and offsets, in float64 so that the comparison measures the
method rather than rounding. Offsets are a few pixels (normal, sigma 2.5) plus, for a tenth of
the taps, 1.5 to 4 times the image size in either direction: samples fall inside, across the
border (some corners outside) and wholly outside the image. Two cases: "a" ALIKED's 3 x 3
kernel with padding 1 and a bias; "b" a 3 x 5 kernel without padding or bias, on a batch of
two.
"""

import argparse
import os
import sys

import torch
from torchvision.ops import deform_conv2d

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "..", "tools"))
from convert_vgg16 import write_ntf  # noqa: E402


def case(g, name, batch, channels, out_channels, height, width, kh, kw, padding, bias):
    x = torch.rand(batch, channels, height, width, generator=g, dtype=torch.float64)
    w = torch.randn(out_channels, channels, kh, kw, generator=g, dtype=torch.float64)
    b = torch.randn(out_channels, generator=g, dtype=torch.float64) if bias else None
    ho, wo = height + 2 * padding - kh + 1, width + 2 * padding - kw + 1
    offset = 2.5 * torch.randn(batch, 2 * kh * kw, ho, wo, generator=g, dtype=torch.float64)
    far = torch.rand(offset.shape, generator=g, dtype=torch.float64) < 0.1
    sign = torch.randint(0, 2, offset.shape, generator=g).to(torch.float64) * 2 - 1
    scale = 1.5 + 2.5 * torch.rand(offset.shape, generator=g, dtype=torch.float64)
    offset = torch.where(far, sign * scale * max(height, width), offset)
    y = deform_conv2d(x, offset, w, b, padding=padding)
    out = [(f"{name}.input", x), (f"{name}.offset", offset), (f"{name}.weight", w),
           (f"{name}.output", y), (f"{name}.padding", torch.tensor([padding]))]
    if bias:
        out.append((f"{name}.bias", b))
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--out", required=True)
    a = p.parse_args()
    torch.set_num_threads(1)
    g = torch.Generator().manual_seed(11)
    tensors = case(g, "a", 1, 6, 5, 9, 11, 3, 3, 1, True)
    tensors += case(g, "b", 2, 4, 3, 8, 10, 3, 5, 0, False)
    write_ntf(a.out, tensors)
    print(f"deform_conv_reference: {len(tensors)} tensors -> {a.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
