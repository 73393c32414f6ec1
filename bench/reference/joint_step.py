#!/usr/bin/env python3
"""PyTorch-eager speed reference for Noctua's joint (TransNet + FeatNet) training step.

One training step of the "joint" method (docs/models.md), written in plain PyTorch
eager mode so that Noctua's C++ step (core/train/training_step.cc, StageTrainer) can be timed
against it on the same card, with the same batch size and image size. It mirrors the C++
step's networks, loss terms, weights and conventions; the dense soft matcher is the naive one
(the whole B x N x H W ZNCC matrix is materialised, as the public code does), i.e. Noctua's
models.matcher_chunk_pixels = 0 path. README.md (next to this file) lists every difference.

The inputs are synthetic but shaped like a real batch: images in [0, 1], source disparity from
a smooth depth field with SGBM-style holes, target disparity forward-warped from the source
through a ground-truth T_ts near the identity (so that ground-truth inliers exist and the pose
loss is live), the In-the-Dark calibration scaled to the image size.

Runs with Debian's python3-torch 1.13 (CPU) and with PyTorch 2.x (CUDA):
  /usr/bin/python3 bench/reference/joint_step.py --device cpu --width 128 --height 96
  python3 bench/reference/joint_step.py --device cuda --width 512 --height 384 --batch 2 \
      --steps 10 --warmup 3 --amp none --json ref.json
"""

import argparse
import contextlib
import json
import math
import platform
import statistics
import sys
import time
import warnings

import torch
import torch.nn as nn
import torch.nn.functional as F

# ---- Constants (Noctua's defaults: core/train/train_options.h, core/models/*, docs/models.md) --

CELL = 16                 # FeatNet keypoint cells (feature_ops.h kCellSize)
DESCRIPTOR_CHANNELS = 960  # 64 + 128 + 256 + 512
NORM_EPS = 1e-10          # descriptor normalisation (NormaliseDescriptors)
TAU = 100.0               # train.match_temperature
W_STYLE = 1e-5            # train.weights.style
W_CONTENT = 1e-5          # train.weights.content
W_POSE = 10.0             # train.weights.pose
W_KEYPOINT = 2.0          # train.weights.keypoint
W_ROTATION = 10.0         # train.weights.rotation (lambda inside the pose loss)
LEARNING_RATE = 1e-5      # train.learning_rate (Adam)
GRAD_CLIP = 2.0           # train.grad_clip_norm
OUTLIER_TOLERANCE = 3.0   # train.outlier_tolerance: planar vehicle-frame error, metres
MIN_INLIERS = 6           # train.min_inliers
STYLE_POWER = 1           # models.style_power (paper's eq. as written)
MIN_DEPTH, MAX_DEPTH = 0.1, 400.0  # camera.min_depth / max_depth
VGG_FALLBACK_SEED = 16    # models.vgg.fallback_seed: the random loss network
MODEL_SEED = 5            # gpu_check's CreateModelBundle seed
SGBM_HOLE = 1e-4          # SGBM output is clamped below at 1e-4 (an invalid disparity)

# UTIAS In-the-Dark, 512 x 384 (core/geometry/stereo_camera.h).
CALIBRATION_512x384 = (387.777, 387.777, 257.446, 197.718, 0.239965)  # fu, fv, cu, cv, b
# Vehicle-to-camera mounting, row-major (core/geometry/frames.h kInTheDarkTsvRowMajor).
T_SV_ROW_MAJOR = (0.000796327, -1.0, 0.0, 0.119873,
                  -0.330472, -0.000263164, -0.943816, 1.49473,
                  0.943815, 0.000751586, -0.330472, 0.354804,
                  0.0, 0.0, 0.0, 1.0)

# torchvision vgg16 `features` convolutions: (index, in, out, block).
VGG16_CONVS = ((0, 3, 64, 1), (2, 64, 64, 1), (5, 64, 128, 2), (7, 128, 128, 2),
               (10, 128, 256, 3), (12, 256, 256, 3), (14, 256, 256, 3),
               (17, 256, 512, 4), (19, 512, 512, 4), (21, 512, 512, 4),
               (24, 512, 512, 5), (26, 512, 512, 5), (28, 512, 512, 5))


# ---- TransNet (core/models/transnet.cc) ------------------------------------------------------

class ReflectConv(nn.Module):
    """Reflection padding of k // 2, then a convolution (with bias)."""

    def __init__(self, cin, cout, kernel, stride=1):
        super().__init__()
        self.pad = nn.ReflectionPad2d(kernel // 2)
        self.conv = nn.Conv2d(cin, cout, kernel, stride=stride)

    def forward(self, x):
        return self.conv(self.pad(x))


class InstanceNorm(nn.InstanceNorm2d):
    """Affine instance norm (eps 1e-5). float32_stats: statistics on a float32 copy, result
    back in the input's dtype (Noctua's InstanceNormImpl under bf16 autocast)."""

    def __init__(self, channels, float32_stats=False):
        super().__init__(channels, affine=True)
        self.float32_stats = float32_stats

    def forward(self, x):
        if not self.float32_stats or x.dtype == torch.float32:
            return super().forward(x)
        return super().forward(x.float()).to(x.dtype)


class TransNet(nn.Module):
    """Johnson et al.'s network: [0, 1] RGB in, [0, 1] RGB out (sigmoid squash by default).
    float32_io: instance-norm statistics and the output squash in float32 (Noctua's bf16)."""

    def __init__(self, output="sigmoid", float32_io=False):
        super().__init__()
        self.output = output
        self.float32_io = float32_io
        norm = lambda c: InstanceNorm(c, float32_io)
        self.conv1, self.in1 = ReflectConv(3, 32, 9), norm(32)
        self.conv2, self.in2 = ReflectConv(32, 64, 3, 2), norm(64)
        self.conv3, self.in3 = ReflectConv(64, 128, 3, 2), norm(128)
        self.res_conv_a = nn.ModuleList([ReflectConv(128, 128, 3) for _ in range(5)])
        self.res_in_a = nn.ModuleList([norm(128) for _ in range(5)])
        self.res_conv_b = nn.ModuleList([ReflectConv(128, 128, 3) for _ in range(5)])
        self.res_in_b = nn.ModuleList([norm(128) for _ in range(5)])
        self.up1, self.up1_in = ReflectConv(128, 64, 3), norm(64)
        self.up2, self.up2_in = ReflectConv(64, 32, 3), norm(32)
        self.out = ReflectConv(32, 3, 9)

    def forward(self, x):
        h = F.relu(self.in1(self.conv1(x)))
        h = F.relu(self.in2(self.conv2(h)))
        h = F.relu(self.in3(self.conv3(h)))
        for ca, ia, cb, ib in zip(self.res_conv_a, self.res_in_a, self.res_conv_b, self.res_in_b):
            h = h + ib(cb(F.relu(ia(ca(h)))))  # no ReLU after the sum
        h = F.interpolate(h, size=(h.shape[2] * 2, h.shape[3] * 2), mode="nearest")
        h = F.relu(self.up1_in(self.up1(h)))
        h = F.interpolate(h, size=(h.shape[2] * 2, h.shape[3] * 2), mode="nearest")
        h = F.relu(self.up2_in(self.up2(h)))
        h = self.out(h)
        if self.float32_io:
            h = h.float()
        return torch.clamp(h, 0.0, 1.0) if self.output == "clamp" else torch.sigmoid(h)


# ---- VGG16 features (core/models/vgg16.cc) ---------------------------------------------------

class Vgg16Features(nn.Module):
    """VGG16 `features` without batch norm, blocks 1..num_blocks; returns the relu taps."""

    def __init__(self, num_blocks):
        super().__init__()
        self.num_blocks = num_blocks
        self.convs = nn.ModuleDict()
        for index, cin, cout, block in VGG16_CONVS:
            if block <= num_blocks:
                self.convs[str(index)] = nn.Conv2d(cin, cout, 3, stride=1, padding=1)

    def forward(self, x):
        taps = []
        convs = list(self.convs.values())
        k = 0
        h = x
        for block in range(1, self.num_blocks + 1):
            if block > 1:
                h = F.max_pool2d(h, 2, 2)
            for _ in range(2 if block <= 2 else 3):
                h = F.relu(convs[k](h))
                k += 1
            taps.append(h)
        return taps  # relu1_2, relu2_2, relu3_3, relu4_3[, relu5_3]


def kaiming_init_vgg(net, seed, fan_in):
    """Kaiming-normal weights (std sqrt(2 / fan)) drawn in index order from a CPU generator
    seeded with `seed`, zero biases: fan_in for the random loss network (InitVgg16Random),
    fan_out for the FeatNet encoder's standard initialisation (InitVgg16Standard)."""
    gen = torch.Generator(device="cpu")
    gen.manual_seed(seed)
    with torch.no_grad():
        for conv in net.convs.values():
            w = conv.weight
            fan = (w.shape[1] if fan_in else w.shape[0]) * w.shape[2] * w.shape[3]
            cpu = torch.empty(w.shape, dtype=torch.float32).normal_(0.0, math.sqrt(2.0 / fan),
                                                                    generator=gen)
            w.copy_(cpu)
            conv.bias.zero_()


class LossNetwork(nn.Module):
    """Fixed VGG16 blocks 1-4 (random fallback weights); applies the ImageNet normalisation."""

    def __init__(self, seed=VGG_FALLBACK_SEED):
        super().__init__()
        self.features = Vgg16Features(4)
        kaiming_init_vgg(self.features, seed, fan_in=True)
        self.register_buffer("mean", torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1))
        for p in self.parameters():
            p.requires_grad_(False)
        self.eval()

    def forward(self, x):
        return self.features((x - self.mean.to(x.dtype)) / self.std.to(x.dtype))


# ---- FeatNet (core/models/featnet.cc, feature_ops.cc) ----------------------------------------

class UpBlock(nn.Module):
    """Bilinear x2 to the skip's size, concatenate [skip, up], then n x (conv3x3, BN, ReLU)."""

    def __init__(self, cin, cout, num_convs):
        super().__init__()
        self.convs = nn.ModuleList()
        self.norms = nn.ModuleList()
        c = cin
        for _ in range(num_convs):
            self.convs.append(nn.Conv2d(c, cout, 3, padding=1, bias=False))
            self.norms.append(nn.BatchNorm2d(cout))
            c = cout

    def forward(self, below, skip):
        up = F.interpolate(below, size=(skip.shape[2], skip.shape[3]), mode="bilinear",
                           align_corners=False)
        h = torch.cat([skip, up], 1)
        for conv, norm in zip(self.convs, self.norms):
            h = F.relu(norm(conv(h)))
        return h


class FeatNetDecoder(nn.Module):
    def __init__(self):
        super().__init__()
        self.up1 = UpBlock(512 + 512, 512, 3)
        self.up2 = UpBlock(512 + 256, 256, 3)
        self.up3 = UpBlock(256 + 128, 128, 2)
        self.up4 = UpBlock(128 + 64, 64, 2)
        self.out = nn.Conv2d(64, 1, 1)

    def forward(self, taps):
        e1, e2, e3, e4, e5 = taps
        h = self.up1(e5, e4)
        h = self.up2(h, e3)
        h = self.up3(h, e2)
        h = self.up4(h, e1)
        return self.out(h)


class FeatNet(nn.Module):
    """VGG16 encoder (e1..e5), detector and score decoders; dense 960-d descriptors.
    float32_heads: the heads (sigmoid scores, the descriptor resizes and concatenation) run
    in float32 on float32 copies of the decoder outputs and e1..e4, autocast off (Noctua's
    FeatNetImpl::forward under bf16)."""

    def __init__(self, seed=MODEL_SEED, float32_heads=False):
        super().__init__()
        self.float32_heads = float32_heads
        self.encoder = Vgg16Features(5)
        kaiming_init_vgg(self.encoder, seed, fan_in=False)
        self.detector = FeatNetDecoder()
        self.score = FeatNetDecoder()

    def forward(self, x):
        H, W = x.shape[2], x.shape[3]
        taps = self.encoder(x)
        detector = self.detector(taps)
        logits = self.score(taps)
        if self.float32_heads and detector.dtype != torch.float32:
            with torch.autocast(device_type=x.device.type, enabled=False):
                return self._heads(detector.float(), logits.float(),
                                   [t.float() for t in taps[:4]], H, W)
        return self._heads(detector, logits, taps[:4], H, W)

    @staticmethod
    def _heads(detector, logits, e1_4, H, W):
        scores = torch.sigmoid(logits)  # models.featnet_score = sigmoid
        dense = []
        for t in e1_4:
            if t.shape[2] != H or t.shape[3] != W:
                t = F.interpolate(t, size=(H, W), mode="bilinear", align_corners=False)
            dense.append(t)
        return detector, scores, torch.cat(dense, 1)


def cell_softmax_keypoints(detector, cell=CELL):
    """(B, 1, H, W) logits -> (B, N, 2) (u, v): softmax-weighted mean pixel of each cell."""
    B, _, H, W = detector.shape
    hc, wc = H // cell, W // cell
    windows = detector.reshape(B, hc, cell, wc, cell).permute(0, 1, 3, 2, 4)
    p = torch.softmax(windows.reshape(B, hc * wc, cell * cell), -1)
    local = torch.arange(cell * cell, device=detector.device, dtype=detector.dtype)
    du = torch.remainder(local, float(cell))
    dv = torch.floor(local / float(cell))
    cy = torch.arange(hc, device=detector.device, dtype=detector.dtype).view(hc, 1)
    cx = torch.arange(wc, device=detector.device, dtype=detector.dtype).view(1, wc)
    cy = cy.expand(hc, wc).reshape(hc * wc)
    cx = cx.expand(hc, wc).reshape(hc * wc)
    u = torch.matmul(p, du) + cx * float(cell)
    v = torch.matmul(p, dv) + cy * float(cell)
    return torch.stack([u, v], -1)


def sample_bilinear(feature_map, points):
    """map (B, C, H, W), points (B, N, 2) -> (B, N, C); grid_sample, align_corners, border.
    The grid takes the map's dtype, as Noctua's SampleBilinear casts the points to it."""
    H, W = feature_map.shape[2], feature_map.shape[3]
    u = points[..., 0] * (2.0 / (W - 1)) - 1.0
    v = points[..., 1] * (2.0 / (H - 1)) - 1.0
    grid = torch.stack([u, v], -1).unsqueeze(1).to(feature_map.dtype)
    s = F.grid_sample(feature_map, grid, mode="bilinear", padding_mode="border",
                      align_corners=True)  # (B, C, 1, N)
    return s.squeeze(2).transpose(1, 2)


def sample_nearest(feature_map, points):
    """Value of the nearest pixel (rounded, clamped); not differentiable in the points."""
    B, C, H, W = feature_map.shape
    p = points.detach()
    u = torch.round(p[..., 0]).clamp(0, W - 1).long()
    v = torch.round(p[..., 1]).clamp(0, H - 1).long()
    index = (v * W + u).unsqueeze(1).expand(B, C, p.shape[1])
    return feature_map.reshape(B, C, H * W).gather(2, index).transpose(1, 2)


def normalise_descriptors(x, dim, eps=NORM_EPS):
    centred = x - x.mean(dim, keepdim=True)
    var = centred.pow(2).mean(dim, keepdim=True)
    return centred / (var + eps).sqrt()


def featnet_outputs(featnet, x):
    """FeatNetOutput: the network, keypoints (float32 geometry, autocast off), descriptors and
    scores sampled there (under the caller's autocast, or in float32 with float32_heads)."""
    detector, scores, dense = featnet(x)
    with torch.autocast(device_type=x.device.type, enabled=False):
        keypoints = cell_softmax_keypoints(detector.float())
    heads = (torch.autocast(device_type=x.device.type, enabled=False) if featnet.float32_heads
             else contextlib.nullcontext())
    with heads:
        kp_desc = normalise_descriptors(sample_bilinear(dense, keypoints), -1)
        kp_scores = sample_bilinear(scores, keypoints).squeeze(-1)
    return {"scores": scores, "descriptors": dense, "keypoints": keypoints,
            "keypoint_descriptors": kp_desc, "keypoint_scores": kp_scores}


# ---- Perceptual losses (core/models/perceptual_loss.cc) --------------------------------------

def gram(f):
    flat = f.reshape(f.shape[0], f.shape[1], f.shape[2] * f.shape[3])
    return torch.bmm(flat, flat.transpose(1, 2))


def perceptual_losses(lossnet, transformed, target, source, power=STYLE_POWER,
                      float32_reductions=False):
    out = lossnet(transformed)
    with torch.no_grad():
        content_taps = lossnet(target)
        style_taps = lossnet(source)
    if float32_reductions and out[0].dtype != torch.float32:
        # Noctua's bf16: Gram matrices and feature differences on float32 copies, autocast off.
        with torch.autocast(device_type=transformed.device.type, enabled=False):
            return _perceptual_reductions([t.float() for t in out],
                                          [t.float() for t in content_taps],
                                          [t.float() for t in style_taps], power)
    return _perceptual_reductions(out, content_taps, style_taps, power)


def _perceptual_reductions(out, content_taps, style_taps, power):
    content = (out[2] - content_taps[2]).pow(2).mean()  # relu3_3
    style = None
    for a, b in zip(out, style_taps):  # relu1_2, relu2_2, relu3_3, relu4_3
        hwc_a = float(a.shape[1] * a.shape[2] * a.shape[3])
        hwc_b = float(b.shape[1] * b.shape[2] * b.shape[3])
        sq = (gram(a) / hwc_a - gram(b) / hwc_b).pow(2).sum((1, 2))
        per = sq if power == 2 else sq.clamp_min(1e-30).sqrt()
        style = per if style is None else style + per
    return style.mean(), content


# ---- Dense soft matching (core/models/soft_matcher.cc, naive path) ----------------------------

def pixel_coordinates(H, W, device):
    j = torch.arange(H * W, device=device)
    return torch.stack([torch.remainder(j, W).float(), torch.div(j, W, rounding_mode="floor")
                        .float()], -1)  # (H W, 2) (u, v)


def match_dense(src_desc, src_scores, tgt_dense, tgt_scores, tau, device_type):
    """Naive soft arg-max over all H W target pixels: materialises the B x N x H W matrix."""
    B, C, H, W = tgt_dense.shape
    y = normalise_descriptors(tgt_dense.reshape(B, C, H * W), 1)
    zncc = torch.bmm(src_desc, y) / float(C)  # (B, N, H W)
    p = torch.softmax(zncc * tau, 2)
    with torch.autocast(device_type=device_type, enabled=False):
        # The soft arg-max coordinates are geometry: float32 even under autocast.
        target_points = torch.matmul(p.float(), pixel_coordinates(H, W, tgt_dense.device))
    t_desc = normalise_descriptors(sample_bilinear(tgt_dense, target_points), -1)
    t_scores = sample_bilinear(tgt_scores, target_points).squeeze(-1)
    zncc_match = (src_desc * t_desc).sum(-1) / float(C)
    weights = 0.5 * (zncc_match + 1.0) * src_scores * t_scores
    return target_points, weights


# ---- Geometry, float32 (stereo_points.cc, pose_losses.cc, svd_pose_torch.cc) -----------------

class Camera:
    def __init__(self, fu, fv, cu, cv, baseline, min_depth=MIN_DEPTH, max_depth=MAX_DEPTH):
        self.fu, self.fv, self.cu, self.cv, self.baseline = fu, fv, cu, cv, baseline
        self.min_disparity = fu * baseline / max_depth
        self.max_disparity = fu * baseline / min_depth

    @staticmethod
    def scaled(width, height):
        """StereoCalibration::Scaled of the 512 x 384 In-the-Dark calibration."""
        fu, fv, cu, cv, b = CALIBRATION_512x384
        sx, sy = width / 512.0, height / 384.0
        return Camera(fu * sx, fv * sy, (cu + 0.5) * sx - 0.5, (cv + 0.5) * sy - 0.5, b)


def back_project(points, disparity, cam):
    """points (B, N, 2), disparity (B, 1, H, W) -> (B, N, 3) points, (B, N) validity."""
    d = sample_nearest(disparity.to(points.dtype), points).squeeze(-1)
    valid = torch.isfinite(d) & (d >= cam.min_disparity) & (d <= cam.max_disparity)
    d = torch.where(valid, d, torch.full_like(d, cam.min_disparity))
    u, v = points[..., 0], points[..., 1]
    inv = cam.baseline / d
    pts = torch.stack([(u - cam.cu) * inv, (v - cam.cv) * inv * (cam.fu / cam.fv), cam.fu * inv],
                      -1)
    return pts, valid


def transform_points(T, points):
    R, t = T[:, :3, :3], T[:, :3, 3]
    return torch.matmul(points, R.transpose(-1, -2)) + t.unsqueeze(1)


def weighted_svd_pose(source, target, weights):
    """Batched differentiable Kabsch: target ~ R source + t."""
    eps = 1e-12 if source.dtype == torch.float64 else 1e-8
    w = weights.unsqueeze(-1)
    wsum = w.sum(1, keepdim=True).clamp_min(eps)
    p_bar = (w * source).sum(1, keepdim=True) / wsum
    q_bar = (w * target).sum(1, keepdim=True) / wsum
    Hm = torch.matmul(((target - q_bar) * w).transpose(1, 2), source - p_bar) / wsum
    U, _, Vh = torch.linalg.svd(Hm, full_matrices=False)
    sign = torch.sign(torch.linalg.det(U) * torch.linalg.det(Vh)).detach()
    ones = torch.ones_like(sign)
    d = torch.stack([ones, ones, sign], -1)
    R = torch.matmul(U * d.unsqueeze(1), Vh)
    t = q_bar.squeeze(1) - torch.matmul(R, p_bar.transpose(1, 2)).squeeze(-1)
    return R, t


def mounting_rotation(device):
    """R_sv of the In-the-Dark mounting, projected onto SO(3) (SE3::FromMatrix)."""
    M = torch.tensor(T_SV_ROW_MAJOR, dtype=torch.float64).view(4, 4)
    U, _, Vh = torch.linalg.svd(M[:3, :3])
    return (U @ Vh).to(device=device, dtype=torch.float32)


def mean_over_usable(per_pair, usable):
    masked = torch.where(usable, per_pair, torch.zeros_like(per_pair))
    return masked.sum() / usable.sum().clamp_min(1).to(per_pair.dtype)


def feature_losses(src_pts, tgt_pts, valid, weights, T_ts, R_sv):
    """Ground-truth inliers (planar), keypoint loss, weighted SVD pose of the usable pairs and
    the pose loss, both with the 'mean' reduction (ComputeFeatureLosses)."""
    B = src_pts.shape[0]
    T = T_ts.to(src_pts.dtype)
    with torch.no_grad():
        p_gt = transform_points(T, src_pts.detach())
        e_v = torch.matmul(p_gt - tgt_pts.detach(), R_sv)  # rows: (R_sv^T e)^T
        error = e_v[..., :2].norm(dim=-1)
        inliers = valid & (error < OUTLIER_TOLERANCE)
        num_inliers = inliers.sum(1)
        usable = num_inliers >= MIN_INLIERS
    num_usable = int(usable.sum().item())
    # Keypoint loss over inliers.
    sq = (transform_points(T, src_pts) - tgt_pts).pow(2).sum(-1)
    total = torch.where(inliers, sq, torch.zeros_like(sq)).sum(1)
    kp = total / (3.0 * inliers.to(sq.dtype).sum(1)).clamp_min(1.0)
    keypoint = mean_over_usable(kp, usable)
    # Pose of the usable pairs only (EstimatePoseUsable), the identity elsewhere.
    w = torch.where(inliers, weights, torch.zeros_like(weights))
    R = torch.eye(3, device=src_pts.device).unsqueeze(0).repeat(B, 1, 1)
    t = torch.zeros(B, 3, device=src_pts.device)
    idx = torch.nonzero(usable).squeeze(1)
    if idx.numel() > 0:
        R_sub, t_sub = weighted_svd_pose(src_pts.index_select(0, idx),
                                         tgt_pts.index_select(0, idx), w.index_select(0, idx))
        R = R.index_copy(0, idx, R_sub)
        t = t.index_copy(0, idx, t_sub)
    C, r = T[:, :3, :3], T[:, :3, 3]
    eye = torch.eye(3, device=C.device, dtype=C.dtype).unsqueeze(0)
    rot = (torch.matmul(C, R.transpose(1, 2)) - eye).pow(2).sum((1, 2)) / 9.0
    trans = (r - t).pow(2).sum(1) / 3.0
    pose = mean_over_usable(trans + W_ROTATION * rot, usable)
    return keypoint, pose, num_usable, num_inliers


# ---- The step (core/train/training_step.cc StageTrainer::ForwardBackward + Step) -------------

class JointStep:
    """amp: "none" (float32); "bf16" (autocast around the networks, the perceptual losses and
    the dense matching); "bf16-nets" (Noctua's train.precision = bf16: autocast around the
    networks only, with instance-norm statistics, TransNet's output, FeatNet's heads, the
    perceptual reductions and the matcher in float32). Geometry, SVD and the feature losses
    are float32 in every mode."""

    def __init__(self, device, amp="none", transnet_output="sigmoid", adam="default"):
        self.device = device
        self.device_type = device.type
        self.nets_bf16 = amp in ("bf16", "bf16-nets")
        self.match_bf16 = amp == "bf16"
        noctua_policy = amp == "bf16-nets"
        torch.manual_seed(MODEL_SEED)  # module constructors draw their initial weights from it
        self.transnet = TransNet(transnet_output, float32_io=noctua_policy).to(device)
        self.featnet = FeatNet(MODEL_SEED, float32_heads=noctua_policy).to(device)
        self.lossnet = LossNetwork().to(device)
        self.float32_reductions = noctua_policy
        self.params = list(self.transnet.parameters()) + list(self.featnet.parameters())
        kwargs = {} if adam == "default" else {"foreach": adam == "foreach"}
        self.optimizer = torch.optim.Adam(self.params, lr=LEARNING_RATE, **kwargs)
        self.R_sv = mounting_rotation(device)

    def autocast(self, on):
        """bf16 autocast when `on`; else leaves the (float32) state as it is."""
        if not on:
            return contextlib.nullcontext()
        return torch.autocast(device_type=self.device_type, dtype=torch.bfloat16)

    def run(self, batch):
        """One optimiser step; returns the loss terms (Python floats) and inlier counts."""
        self.optimizer.zero_grad(set_to_none=True)
        src = batch["source"].to(self.device, non_blocking=False)
        tgt = batch["target"].to(self.device, non_blocking=False)
        self.transnet.train()
        self.featnet.train()
        self.lossnet.eval()
        terms = {}
        with self.autocast(self.nets_bf16):
            transformed = self.transnet(tgt)
            fs = featnet_outputs(self.featnet, src)
            ft = featnet_outputs(self.featnet, transformed)
            style, content = perceptual_losses(self.lossnet, transformed, tgt, src,
                                               float32_reductions=self.float32_reductions)
        total = torch.zeros((), device=self.device)
        total = total + W_STYLE * style.float()
        terms["style"] = style.item()
        total = total + W_CONTENT * content.float()
        terms["content"] = content.item()
        cam = batch["camera"]
        with self.autocast(self.match_bf16):
            target_points, weights = match_dense(
                fs["keypoint_descriptors"], fs["keypoint_scores"], ft["descriptors"],
                ft["scores"], TAU, self.device_type)
        with torch.autocast(device_type=self.device_type, enabled=False):
            src_kp = fs["keypoints"].float()
            src_pts, src_valid = back_project(src_kp, batch["source_disparity"].to(self.device),
                                              cam)
            tgt_pts, tgt_valid = back_project(target_points.float(),
                                              batch["target_disparity"].to(self.device), cam)
            valid = src_valid & tgt_valid
            weights = torch.where(valid, weights.float(), torch.zeros_like(weights.float()))
            keypoint, pose, num_usable, num_inliers = feature_losses(
                src_pts, tgt_pts, valid, weights, batch["T_ts"].to(self.device), self.R_sv)
        if num_usable > 0:
            total = total + W_KEYPOINT * keypoint
            terms["keypoint"] = keypoint.item()
            total = total + W_POSE * pose
            terms["pose"] = pose.item()
        terms["total"] = total.item()
        if not math.isfinite(terms["total"]):
            raise RuntimeError("non-finite loss: %r" % terms)
        total.backward()
        torch.nn.utils.clip_grad_norm_(self.params, GRAD_CLIP)
        self.optimizer.step()
        return terms, num_usable, num_inliers


# ---- Synthetic batch -------------------------------------------------------------------------

def smooth_noise(shape, down, gen, device):
    B, C, H, W = shape
    lo = torch.rand(B, C, max(H // down, 2), max(W // down, 2), generator=gen, device=device)
    return F.interpolate(lo, size=(H, W), mode="bilinear", align_corners=False)


def rotation_from_axis_angle(w):
    """(B, 3) float64 axis-angle -> (B, 3, 3) (Rodrigues)."""
    theta = w.norm(dim=1, keepdim=True).clamp_min(1e-12)
    k = w / theta
    K = torch.zeros(w.shape[0], 3, 3, dtype=w.dtype, device=w.device)
    K[:, 0, 1], K[:, 0, 2] = -k[:, 2], k[:, 1]
    K[:, 1, 0], K[:, 1, 2] = k[:, 2], -k[:, 0]
    K[:, 2, 0], K[:, 2, 1] = -k[:, 1], k[:, 0]
    s, c = torch.sin(theta).unsqueeze(-1), torch.cos(theta).unsqueeze(-1)
    eye = torch.eye(3, dtype=w.dtype, device=w.device).unsqueeze(0)
    return eye + s * K + (1 - c) * torch.matmul(K, K)


def make_batch(B, H, W, device, seed, host_inputs=False):
    """Images in [0, 1]; source disparity of a smooth 3 - 4.5 m depth field with 3 % SGBM holes;
    T_ts near the identity; target disparity forward-warped through T_ts (nearest surface
    wins, small gaps filled) with 3 % holes of its own."""
    gen = torch.Generator(device=device)
    gen.manual_seed(seed)
    cam = Camera.scaled(W, H)
    source = (0.6 * smooth_noise((B, 3, H, W), 16, gen, device)
              + 0.3 * smooth_noise((B, 3, H, W), 4, gen, device)
              + 0.1 * torch.rand(B, 3, H, W, generator=gen, device=device)).clamp(0, 1)
    target = (0.35 * source + 0.1 * smooth_noise((B, 3, H, W), 8, gen, device)
              + 0.05 * torch.rand(B, 3, H, W, generator=gen, device=device)).clamp(0, 1)
    depth = 3.0 + 1.5 * smooth_noise((B, 1, H, W), 8, gen, device)
    src_disp = cam.fu * cam.baseline / depth
    holes = torch.rand(B, 1, H, W, generator=gen, device=device) < 0.03
    src_disp = torch.where(holes, torch.full_like(src_disp, SGBM_HOLE), src_disp)

    # Ground truth: yaw (about the camera's y axis) up to 2 deg, roll/pitch up to 0.5 deg,
    # translation up to 0.3 m sideways, 0.05 m vertically, 0.6 m along the optical axis.
    u01 = lambda *s: torch.rand(*s, generator=gen, device=device, dtype=torch.float64)
    deg = math.pi / 180.0
    aa = torch.stack([(u01(B) * 2 - 1) * 0.5 * deg, (u01(B) * 2 - 1) * 2.0 * deg,
                      (u01(B) * 2 - 1) * 0.5 * deg], 1)
    t = torch.stack([(u01(B) * 2 - 1) * 0.3, (u01(B) * 2 - 1) * 0.05, (u01(B) * 2 - 1) * 0.6], 1)
    T_ts = torch.eye(4, dtype=torch.float64, device=device).unsqueeze(0).repeat(B, 1, 1)
    T_ts[:, :3, :3] = rotation_from_axis_angle(aa)
    T_ts[:, :3, 3] = t

    # Forward-warp the source disparity into the target image.
    pix = pixel_coordinates(H, W, device).unsqueeze(0).expand(B, H * W, 2)
    d = src_disp.reshape(B, H * W)
    ok = d >= cam.min_disparity
    inv = cam.baseline / d.clamp_min(cam.min_disparity)
    P = torch.stack([(pix[..., 0] - cam.cu) * inv, (pix[..., 1] - cam.cv) * inv * cam.fu / cam.fv,
                     cam.fu * inv], -1)
    Pt = transform_points(T_ts.float(), P)
    z = Pt[..., 2]
    ok = ok & (z > MIN_DEPTH)
    zs = z.clamp_min(MIN_DEPTH)
    ut = torch.round(cam.fu * Pt[..., 0] / zs + cam.cu)
    vt = torch.round(cam.fv * Pt[..., 1] / zs + cam.cv)
    ok = ok & (ut >= 0) & (ut <= W - 1) & (vt >= 0) & (vt <= H - 1)
    index = torch.where(ok, vt * W + ut, torch.zeros_like(ut)).long()
    values = torch.where(ok, cam.fu * cam.baseline / zs, torch.full_like(zs, SGBM_HOLE))
    tgt_disp = torch.full((B, H * W), SGBM_HOLE, device=device)
    with warnings.catch_warnings():  # torch 1.13: "scatter_reduce() is in beta"
        warnings.simplefilter("ignore", UserWarning)
        tgt_disp.scatter_reduce_(1, index, values, reduce="amax", include_self=True)
    tgt_disp = tgt_disp.view(B, 1, H, W)
    for _ in range(2):
        filled = F.max_pool2d(tgt_disp, 3, 1, 1)
        tgt_disp = torch.where(tgt_disp <= 2 * SGBM_HOLE, filled, tgt_disp)
    holes = torch.rand(B, 1, H, W, generator=gen, device=device) < 0.03  # the target's own
    tgt_disp = torch.where(holes, torch.full_like(tgt_disp, SGBM_HOLE), tgt_disp)

    batch = {"source": source, "target": target, "source_disparity": src_disp,
             "target_disparity": tgt_disp, "T_ts": T_ts, "camera": cam}
    if host_inputs:  # as Noctua's PairBatch: CPU tensors, moved to the device inside the step
        for k in ("source", "target", "source_disparity", "target_disparity", "T_ts"):
            batch[k] = batch[k].cpu()
    return batch


# ---- Driver ----------------------------------------------------------------------------------

def count_flops(step, batch):
    """FLOPs of one whole step (forward + backward) via FlopCounterMode (torch >= 2.1), or None."""
    try:
        from torch.utils.flop_counter import FlopCounterMode
    except ImportError:
        return None
    try:
        counter = FlopCounterMode(display=False)
        with counter:
            step.run(batch)
        return int(counter.get_total_flops())
    except Exception as e:  # a changed API: say so, keep the timings
        print("reference joint step: FLOP count failed: %s" % e, file=sys.stderr)
        return None


def cpu_name():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def backend_flags():
    """TF32 and cuDNN settings in force (PyTorch's defaults unless the caller changed them)."""
    with warnings.catch_warnings():  # newer torch deprecates allow_tf32 in favour of
        warnings.simplefilter("ignore")  # fp32_precision; reading it is still fine
        return {"tf32_matmul": bool(torch.backends.cuda.matmul.allow_tf32),
                "tf32_cudnn": bool(torch.backends.cudnn.allow_tf32),
                "cudnn_benchmark": bool(torch.backends.cudnn.benchmark)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cpu", help="cpu or cuda (cuda:N)")
    ap.add_argument("--width", type=int, default=512)
    ap.add_argument("--height", type=int, default=384)
    ap.add_argument("--batch", type=int, default=2)
    ap.add_argument("--steps", type=int, default=10, help="timed steps")
    ap.add_argument("--warmup", type=int, default=3, help="untimed steps first")
    ap.add_argument("--amp", choices=("none", "bf16", "bf16-nets"), default="none",
                    help="bf16: torch.autocast around the networks, perceptual losses and "
                         "matching; bf16-nets: Noctua's train.precision=bf16 policy (autocast "
                         "for the networks' convolutions, heads and matcher in float32)")
    ap.add_argument("--transnet-output", choices=("sigmoid", "clamp"), default="sigmoid")
    ap.add_argument("--host-inputs", action="store_true",
                    help="keep the batch on the CPU and copy it inside the timed step, as "
                         "Noctua's StageTrainer does")
    ap.add_argument("--adam", choices=("default", "foreach", "loop"), default="default",
                    help="Adam implementation: PyTorch's default (foreach on CUDA), or forced; "
                         "loop = one parameter at a time, as libtorch's C++ Adam")
    ap.add_argument("--no-flops", action="store_true", help="skip the FLOP count")
    ap.add_argument("--require-pose", action="store_true",
                    help="exit 2 unless the last timed step had a usable pair (pose loss live)")
    ap.add_argument("--seed", type=int, default=0, help="synthetic batch seed")
    ap.add_argument("--json", default="", help="write the results here")
    args = ap.parse_args(argv)

    if args.width % 16 or args.height % 16 or args.width < 32 or args.height < 32:
        ap.error("width and height must be multiples of 16, at least 32")
    if args.batch < 1 or args.steps < 1 or args.warmup < 0:
        ap.error("batch and steps must be >= 1, warmup >= 0")
    device = torch.device(args.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        ap.error("--device cuda: CUDA is not available to this torch")
    on_cuda = device.type == "cuda"

    def sync():
        if on_cuda:
            torch.cuda.synchronize(device)

    step = JointStep(device, args.amp, args.transnet_output, args.adam)
    batch = make_batch(args.batch, args.height, args.width, device, args.seed, args.host_inputs)

    for _ in range(args.warmup):
        step.run(batch)
    sync()
    if on_cuda:
        torch.cuda.reset_peak_memory_stats(device)
    times, history = [], []
    for _ in range(args.steps):
        sync()
        t0 = time.perf_counter()
        terms, usable, inliers = step.run(batch)
        sync()
        times.append(time.perf_counter() - t0)
        history.append(terms)
    peak = torch.cuda.max_memory_allocated(device) if on_cuda else None
    flops = None if args.no_flops else count_flops(step, batch)

    median = statistics.median(times)
    mean = sum(times) / len(times)
    result = {
        "what": "PyTorch-eager reference of Noctua's joint training step (naive dense matcher)",
        "torch": torch.__version__,
        "python": platform.python_version(),
        "device": str(device),
        "device_name": torch.cuda.get_device_name(device) if on_cuda else cpu_name(),
        "cpu_threads": torch.get_num_threads(),
        "cuda": torch.version.cuda if on_cuda else None,
        "backend": backend_flags() if on_cuda else None,
        "adam": args.adam,
        "matcher": "naive (full B x N x H W matrix)",
        "width": args.width, "height": args.height, "batch": args.batch,
        "keypoints_per_image": (args.width // CELL) * (args.height // CELL),
        "steps": args.steps, "warmup": args.warmup, "amp": args.amp,
        "host_inputs": args.host_inputs,
        "step_ms": [1000.0 * s for s in times],
        "ms_per_step_median": 1000.0 * median,
        "ms_per_step_mean": 1000.0 * mean,
        "pairs_per_s": args.batch / median,
        "pairs_per_s_mean": args.batch / mean,
        "peak_cuda_bytes": peak,
        "peak_cuda_gib": peak / 2.0 ** 30 if peak is not None else None,
        "flops_per_step": flops,
        "tflops_per_s": flops / median / 1e12 if flops else None,
        "usable_pairs_last_step": usable,
        "inliers_last_step": inliers.tolist(),
        "losses_first_timed_step": history[0],
        "losses_last_timed_step": history[-1],
    }
    finite = all(math.isfinite(v) for h in history for v in h.values())
    result["finite"] = finite
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
            f.write("\n")

    losses = " ".join("%s=%.4g" % (k, v) for k, v in history[-1].items())
    print("reference joint step: torch %s, %s (%s), %dx%d batch %d, amp %s: median %.1f ms/step "
          "(mean %.1f), %.2f pairs/s, peak %s, %s, usable %d/%d, inliers %s; %s"
          % (torch.__version__, result["device"], result["device_name"], args.width,
             args.height, args.batch, args.amp, 1000.0 * median, 1000.0 * mean,
             result["pairs_per_s"],
             "%.2f GiB" % result["peak_cuda_gib"] if peak is not None else "n/a",
             "%.3g GFLOP/step (%.1f TFLOP/s)" % (flops / 1e9, result["tflops_per_s"])
             if flops else "FLOPs n/a", usable, args.batch, inliers.tolist(), losses))
    if not finite:
        print("reference joint step: NON-FINITE LOSS", file=sys.stderr)
        return 1
    if usable == 0:
        print("reference joint step: warning: no usable pair, the pose loss did not run",
              file=sys.stderr)
        if args.require_pose:
            return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
