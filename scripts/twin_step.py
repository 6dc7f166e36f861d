#!/usr/bin/env python3
"""PyTorch-eager twin of one training step of `repro train --config configs/complete.toml`.

Issue 19 compares the Rust trainer's GPU step time with plain PyTorch on the same card: this script
builds the complete method's networks at paper size (or `--tiny` ones for a CPU self-test), runs
`--warmup` untimed and `--steps` timed training steps on random data, counts the FLOPs of one more
step with `torch.utils.flop_counter.FlopCounterMode`, optionally measures the card's dense matmul
rate (`--matmul`), and prints a summary (and, with `--json PATH`, one JSON object). Only torch and the
standard library are needed.

The twin follows the Rust code (not the paper text). Networks (crates/nets/src), with the same
parameter names, shapes and counts:
- depth: `MultiTaskDepthNet` (depth.rs) = ResNet-50 encoder (resnet.rs; ImageNet normalisation
  inside, five feature maps) + a depth and a transmission decoder (decoder.rs: monodepth2's, 3x3
  reflection-padded convs + ELU, nearest x2 up-sampling for `pyramid_grid = "centre"`, skips,
  sigmoid heads at scales 0..3), channels [16, 32, 64, 128, 256];
- clear: `ClearImageNet` = ResNet-50 + a 3-channel decoder;
- pose: `PoseNet` (pose.rs) = ResNet-18 on stacked pairs (6-channel stem), fc1, fc2 (512, ReLU,
  dropout 0.3), per-pair `init_pose` head, 2-layer BiLSTM (lstm.rs, 1000 hidden, input 512 + 6),
  `regressor` (zero weights, bias = initial_pose / pose_scale), explainability-mask decoder;
- disc: `Discriminator` (discriminator.rs) = 5 stride-2 3x3 convs 64..512 (BN but on the first,
  LeakyReLU 0.2), global average pool, fc -> 1;
- vgg: `Vgg16Features` (vgg.rs) = torchvision VGG-16 `features[0..=25]` (relu5_1), frozen.
Batch norm takes an explicit train flag (`forward_t(x, train)` in Rust) through `F.batch_norm`.

One step (apps/repro/src/train/cycle.rs `train_step`), with the complete config's values (target
"centre", full_resolution_scales, auto_mask, depth_unit "snippet", backward_pose_bn "eval",
backward_pose_input "pair", detach_backward_input, backward_depth_grad = false, valid_mask = false,
cycle_gradient "both", backward_pose_grad 1, edge-aware smoothness, 4 scales):
 1. the batch (B, L, 3, H, W) and K (B, 3, 3) are copied host -> device (`Trainer::train_step`);
 2. `forward_pass`: the depth module on all B*L frames (train mode: depth + transmission at 4
    scales); the pose net on the snippet (B*(L-1) pairs, train mode, masks); `pose_vec_to_matrix`;
    `levels::build` (each scale's disparity and masks bilinearly up-sampled to H x W, area-pooled
    native frames, level intrinsics); `forward_half` = `half_cycle` over 4 scales: the centre frame
    from both neighbours (2 warps per scale, `reconstruct`: backproject, project, grid_sample
    bilinear/border/align_corners), Eq. 5 (L1 + SSIM, explainability mask, L_reg, auto-mask identity
    errors, per-pixel minimum over the 2 views and 2 identities), Eq. 11 per view, all averaged
    over scales; the warp depth is the snippet-normalised depth, recomputed at every call as
    `Level::depth` does;
 3. `add_backward_half` / `backward_half` / `backward_pose`: Î_pre (the reconstruction from frame
    c+1, detached) and I_cur = frame c+1 as a two-frame snippet through the pose net with batch norm
    and dropout in eval mode (B pairs, masks); T(p_b)^-1; `half_cycle` over 4 scales (1 warp per
    scale, depth detached, the backward masks up-sampled to H x W, Mean reduction with auto-mask);
    L_cyc = mean ||p_f - p_b|| of pair c;
 4. `judge`: for both halves the discriminator (train mode) on the synthesised full-size image
    (LSGAN generator term) and VGG-16 relu5_1 of the synthesised and the real image (L_per, MSE);
 5. `smoothness`: Eq. 6 on every frame's native-size disparity at each scale, weight 1/2^s;
 6. `multitask_terms` (extras.rs): the clear-image net on all B*L frames (train mode); without
    gradient the airlight (dark channel 15, stable sorts, median of the 0.1 % brightest) and the
    traditional transmission (dark channel of I/A, guided filter r = 20 on the grey image with
    cumulative sums in float64); L_rec = mean_i ||J t + A (1 - t) - I||_F and L_aux = mean_i
    ||t - t_tra||_F at every scale, averaged;
 7. Eq. 13 with the [loss] weights (mask_reg weighted photometric * mask_reg), the finiteness check
    of every term, `zero_grad`, `backward`, the generator gradient norm;
 8. the discriminator: `zero_grad` (it clears what the generator's backward left in D), for both
    halves D(real) and D(fake.detach()) in train mode, LSGAN loss summed over the halves, its value,
    D(real)/D(fake) means, backward, gradient norm;
 9. Adam steps of the generator (depth + pose + clear: `Networks::generator_stores`) and the
    discriminator, lr 1e-4, betas (0.9, 0.999), eps 1e-8, no weight decay.
This is the steady-state step: `backward_start_step = 0` and no rotation warm-up in complete.toml,
so every term is on from step 0 (a warm-up would only drop the backward half).

Simplifications, none of which changes the FLOP-relevant structure:
- Random images in [0, 1] and a fixed KITTI-like K (fx = 718.856 * W/1241, fy = 718.856 * H/376,
  cx = 607.19 * W/1241, cy = 185.22 * H/376, for W x H = 416 x 128; scaled the same way for other
  sizes) instead of the loader; random initialisation (the Rust inits, not its seeds).
- Diagnostics that only feed the log are not computed: the disparity / pose / yaw statistics
  (`disparity_diagnostics`, `pose_diagnostics`, `yaw_diagnostics`), the auto-masked share of
  `half_cycle` (a `double_value` per scale), the airlight positivity check of
  `traditional_transmission` (a `double_value`) and the PNG sample tensors copied to the CPU in
  `generator_pass`. In Rust each of these is a small reduction plus a device sync.
- The finiteness checks read all loss values in one device->host copy, and gradient norms use
  `torch._foreach_norm` with one `.item()`, as Rust's `Adam::grad_norm` now does (one read of the
  f64 sum of every variable's squared norm; before, one `double_value` per tensor: 514 syncs for
  the generator, 16 for D).
- Adam is `torch.optim.Adam` (its default foreach implementation on CUDA), the same update as
  apps/repro/src/train/adam.rs (L2 decay 0, bias correction) in a few multi-tensor kernels instead
  of about a dozen kernels per tensor.
- SSIM uses reflection padding + 3x3 `avg_pool2d` (monodepth2's form, `--ssim pool`, the default);
  `--ssim shifted` reproduces crates/losses/src/ssim.rs's CPU-oriented formulation (padding built by
  `cat` of slices, box sums from shifted views). Same values either way.
- The backward pose pass runs the BiLSTM in training mode by default (`--backward-lstm train`), as
  Rust's `BiLstm::forward_t` does whenever the LSTM's inter-layer dropout is 0 (numerically the same
  as evaluation mode). Before that fix the Rust code passed `train = false` to `at::lstm` there
  (backward_pose_bn = "eval"), and on CUDA with cuDNN the backward through it (L_cyc and the
  backward image losses reach p_b) fails with "cudnn RNN backward can only be called in training
  mode". `--backward-lstm eval` reproduces that old call (expect the error on CUDA).
- `--precision bf16` autocasts the networks and losses but keeps the warp's projection
  (`reconstruct`) in float32: pixel coordinates up to 416 in bfloat16 would be off by pixels. The
  Rust trainer has no bf16 path (tch 0.24 exposes only float16 autocast; scripts/gpu-check.sh).
- FlopCounterMode has no formula for `nn.LSTM`'s fused kernels (cuDNN's `_cudnn_rnn`, the CPU
  one): the BiLSTM's FLOPs are counted analytically (2 * 4H * (in + H) per layer, direction, time
  step and sample, x3 for forward + backward, both pose passes) and added to the measured total for
  the achieved rate; at paper size they are about 0.1 % of the step.
"""

import argparse
import json
import math
import os
import statistics
import sys
import time
import warnings

import torch
import torch.nn as nn
import torch.nn.functional as F

# ---------------------------------------------------------------------------------------------
# Configuration (configs/complete.toml) and the tiny CPU self-test variant.
# ---------------------------------------------------------------------------------------------

PAPER_MODEL = dict(
    depth_layers=50, clear_layers=50, pose_layers=18, encoder_width=64,
    decoder_channels=[16, 32, 64, 128, 256], lstm_hidden=1000, lstm_layers=2, pose_feature=512,
    dropout=0.3, disc_width=64, disc_max_width=512, disc_layers=5, vgg_width=64, vgg_layer=25,
    scales=4, pose_scale=0.01, initial_pose=[0.0, 0.0, 0.0, 0.0, 0.0, -0.005],
)
TINY_MODEL = dict(
    PAPER_MODEL, depth_layers=18, clear_layers=18, encoder_width=8,
    decoder_channels=[4, 8, 16, 32, 64], lstm_hidden=32, pose_feature=32,
    disc_width=8, disc_max_width=64, disc_layers=4, vgg_width=8,
)
LOSS = dict(photometric=1.0, ssim_alpha=0.85, mask_reg=0.2, smoothness=0.001, gan=0.01,
            cycle=0.1, gradient=0.5, perceptual=0.01, rec=0.005, aux=0.005)
HAZE = dict(dark_patch=15, omega=0.95, guided_radius=20, guided_eps=1e-3)
OPTIM = dict(lr=1e-4, disc_lr=1e-4, betas=(0.9, 0.999), eps=1e-8)
MEAN_DEPTH = 0.1          # [recipe] mean_depth
MIN_DEPTH, MAX_DEPTH = 0.1, 100.0   # fogvo_warp::{MIN_DEPTH, MAX_DEPTH}
MIN_PROJECTED_DEPTH = 1e-3
INSIDE_TOLERANCE_PX = 1e-3
MASK_LOG_EPS = 1e-12
AUTO_MASK_TIE = 1e-5
DISPARITY_MEAN_EPS = 1e-7
SMALL_ANGLE_SQ = 1e-4
AIRLIGHT_TOP_FRACTION = 0.001
LUMA = (0.299, 0.587, 0.114)
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
BN_MOMENTUM, BN_EPS = 0.1, 1e-5
LEAKY_SLOPE = 0.2

# Parameter counts of the Rust nets at paper size: the safetensors of a checkpoint of
# `repro train --config configs/complete.toml --steps 1` (batch-norm running statistics excluded,
# as apps/repro/src/train/checkpoint.rs `parameter_counts` counts). VGG-16 is not checkpointed.
RUST_PARAMS_PAPER = {"depth": 41_536_232, "pose": 51_055_040, "clear": 32_526_460,
                     "disc": 3_912_705}

# ---------------------------------------------------------------------------------------------
# Networks
# ---------------------------------------------------------------------------------------------


class BatchNorm(nn.BatchNorm2d):
    """nn.BatchNorm2d whose forward takes the train flag explicitly (Rust's `forward_t`)."""

    def forward(self, x, train):  # noqa: D401  (signature differs on purpose)
        return F.batch_norm(x, self.running_mean, self.running_var, self.weight, self.bias,
                            train, BN_MOMENTUM, BN_EPS)


def resnet_conv(c_in, c_out, k, stride, pad):
    conv = nn.Conv2d(c_in, c_out, k, stride, pad, bias=False)
    nn.init.kaiming_normal_(conv.weight, mode="fan_out", nonlinearity="relu")
    return conv


class Block(nn.Module):
    """Basic (two 3x3) or bottleneck (1x1, 3x3 with the stride, 1x1 x4) residual block."""

    def __init__(self, c_in, planes, stride, bottleneck):
        super().__init__()
        c_out = planes * 4 if bottleneck else planes
        if bottleneck:
            specs = [(c_in, planes, 1, 1, 0), (planes, planes, 3, stride, 1),
                     (planes, c_out, 1, 1, 0)]
        else:
            specs = [(c_in, planes, 3, stride, 1), (planes, planes, 3, 1, 1)]
        self.n = len(specs)
        for i, (ci, co, k, s, p) in enumerate(specs):
            setattr(self, f"conv{i + 1}", resnet_conv(ci, co, k, s, p))
            setattr(self, f"bn{i + 1}", BatchNorm(co))
        self.downsample = None
        if stride != 1 or c_in != c_out:
            self.downsample = nn.ModuleList([resnet_conv(c_in, c_out, 1, stride, 0),
                                             BatchNorm(c_out)])

    def forward(self, x, train):
        y = x
        for i in range(self.n):
            y = getattr(self, f"bn{i + 1}")(getattr(self, f"conv{i + 1}")(y), train)
            if i != self.n - 1:
                y = F.relu(y)
        short = x if self.downsample is None else self.downsample[1](self.downsample[0](x), train)
        return F.relu(y + short)


class ResNetEncoder(nn.Module):
    """torchvision ResNet-18/34/50 without avgpool/fc; returns the five feature maps."""

    def __init__(self, layers, in_frames, width, channels_last=False):
        super().__init__()
        blocks = {18: [2, 2, 2, 2], 34: [3, 4, 6, 3], 50: [3, 4, 6, 3]}[layers]
        bottleneck = layers == 50
        e = 4 if bottleneck else 1
        self.channels = [width, width * e, 2 * width * e, 4 * width * e, 8 * width * e]
        self.channels_last = channels_last
        self.conv1 = resnet_conv(3 * in_frames, width, 7, 2, 3)
        self.bn1 = BatchNorm(width)
        c_in = width
        for s, n in enumerate(blocks):
            stage = nn.ModuleList()
            for b in range(n):
                stage.append(Block(c_in, width << s, (1 if s == 0 else 2) if b == 0 else 1,
                                   bottleneck))
                c_in = self.channels[s + 1]
            setattr(self, f"layer{s + 1}", stage)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN * in_frames).view(1, -1, 1, 1),
                             persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD * in_frames).view(1, -1, 1, 1),
                             persistent=False)

    def forward(self, images, train):
        x = (images - self.mean) / self.std
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        f0 = F.relu(self.bn1(self.conv1(x), train))
        y = F.max_pool2d(f0, 3, 2, 1)
        feats = [f0]
        for s in range(4):
            for block in getattr(self, f"layer{s + 1}"):
                y = block(y, train)
            feats.append(y)
        return feats


def reflect_conv(c_in, c_out):
    """monodepth2's Conv3x3: reflection padding 1, then an unpadded 3x3 conv with bias."""
    return nn.Conv2d(c_in, c_out, 3, 1, 1, bias=True, padding_mode="reflect")


class ConvBlock(nn.Module):
    def __init__(self, c_in, c_out):
        super().__init__()
        self.conv = reflect_conv(c_in, c_out)

    def forward(self, x):
        return F.elu(self.conv(x))


class Decoder(nn.Module):
    """monodepth2 decoder: stages 4..0, nearest x2, skips, sigmoid heads at scales 0..3."""

    def __init__(self, enc, dec, out_channels):
        super().__init__()
        self.n_scales = 4
        for i in range(4, -1, -1):
            c_in = enc[4] if i == 4 else dec[i + 1]
            self.add_module(f"upconv_{i}_0", ConvBlock(c_in, dec[i]))
            skip = enc[i - 1] if i > 0 else 0
            self.add_module(f"upconv_{i}_1", ConvBlock(dec[i] + skip, dec[i]))
        for s in range(self.n_scales):
            self.add_module(f"head_{s}", reflect_conv(dec[s], out_channels))

    def forward(self, feats):
        outs = [None] * self.n_scales
        x = feats[4]
        for i in range(4, -1, -1):
            x = getattr(self, f"upconv_{i}_0")(x)
            x = F.interpolate(x, scale_factor=2, mode="nearest")
            if i > 0:
                x = torch.cat([x, feats[i - 1]], 1)
            x = getattr(self, f"upconv_{i}_1")(x)
            if i < self.n_scales:
                outs[i] = torch.sigmoid(getattr(self, f"head_{i}")(x))
        return outs


class MultiTaskDepthNet(nn.Module):
    def __init__(self, m, channels_last):
        super().__init__()
        self.encoder = ResNetEncoder(m["depth_layers"], 1, m["encoder_width"], channels_last)
        self.depth_decoder = Decoder(self.encoder.channels, m["decoder_channels"], 1)
        self.transmission_decoder = Decoder(self.encoder.channels, m["decoder_channels"], 1)

    def forward(self, images, train):
        feats = self.encoder(images, train)
        return self.depth_decoder(feats), self.transmission_decoder(feats)


class ClearImageNet(nn.Module):
    def __init__(self, m, channels_last):
        super().__init__()
        self.encoder = ResNetEncoder(m["clear_layers"], 1, m["encoder_width"], channels_last)
        self.decoder = Decoder(self.encoder.channels, m["decoder_channels"], 3)

    def forward(self, images, train):
        return self.decoder(self.encoder(images, train))


class PoseNet(nn.Module):
    """ResNet-18 on pairs + fc1/fc2 + init_pose + BiLSTM + regressor + mask decoder."""

    def __init__(self, m, channels_last):
        super().__init__()
        self.encoder = ResNetEncoder(m["pose_layers"], 2, m["encoder_width"], channels_last)
        ch = self.encoder.channels
        fd = m["pose_feature"]
        self.feature_dim, self.dropout = fd, m["dropout"]
        self.fc1 = nn.Linear(ch[4], fd)
        self.fc2 = nn.Linear(fd, fd)
        self.init_pose = nn.Linear(fd, 6)
        self.lstm = nn.LSTM(fd + 6, m["lstm_hidden"], m["lstm_layers"], batch_first=True,
                            bidirectional=True, dropout=0.0)
        self.regressor = nn.Linear(2 * m["lstm_hidden"], 6)
        scales = [m["pose_scale"]] * 6
        with torch.no_grad():  # PoseNetConfig::initial_pose: zero weights, bias p0 / scale
            self.regressor.weight.zero_()
            self.regressor.bias.copy_(torch.tensor([p / s for p, s in
                                                    zip(m["initial_pose"], scales)]))
        self.mask_decoder = Decoder(ch, m["decoder_channels"], 1)
        self.register_buffer("scales", torch.tensor(scales), persistent=False)

    def forward(self, snippet, train, lstm_train=None):
        b, l, _, h, w = snippet.shape
        n = l - 1
        pairs = torch.cat([snippet[:, :n], snippet[:, 1:]], 2).reshape(b * n, 6, h, w)
        feats = self.encoder(pairs, train)
        pooled = F.adaptive_avg_pool2d(feats[4], 1).flatten(1)
        f = F.dropout(F.relu(self.fc1(pooled)), self.dropout, train)
        f = F.dropout(F.relu(self.fc2(f)), self.dropout, train)
        initial = (self.init_pose(f) * self.scales).view(b, n, 6)
        zeros = initial.new_zeros(b, 1, 6)
        previous = torch.cat([zeros, initial[:, :n - 1]], 1)
        lstm_in = torch.cat([f.view(b, n, self.feature_dim), previous], 2)
        self.lstm.train(train if lstm_train is None else lstm_train)
        hidden, _ = self.lstm(lstm_in)
        poses = self.regressor(hidden) * self.scales
        masks = [mk.view(b, n, mk.shape[2], mk.shape[3]) for mk in self.mask_decoder(feats)]
        return poses, initial, masks


class DiscLayer(nn.Module):
    def __init__(self, c_in, c_out, first):
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, 3, 2, 1, bias=first)
        self.bn = None if first else BatchNorm(c_out)


class Discriminator(nn.Module):
    def __init__(self, m, channels_last):
        super().__init__()
        self.channels_last = channels_last
        self.layers = nn.ModuleList()
        c_in = 3
        for k in range(m["disc_layers"]):
            c_out = min(m["disc_width"] << k, m["disc_max_width"])
            self.layers.append(DiscLayer(c_in, c_out, k == 0))
            c_in = c_out
        self.fc = nn.Linear(c_in, 1)

    def forward(self, images, train):
        x = images
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        for layer in self.layers:
            x = layer.conv(x)
            if layer.bn is not None:
                x = layer.bn(x, train)
            x = F.leaky_relu(x, LEAKY_SLOPE)
        return self.fc(F.adaptive_avg_pool2d(x, 1).flatten(1))


VGG16_CFG = [64, 64, 0, 128, 128, 0, 256, 256, 256, 0, 512, 512, 512, 0, 512, 512, 512, 0]


class Vgg16Features(nn.Module):
    """torchvision VGG-16 `features[0..=output_layer]`, frozen (gradients reach the input only)."""

    def __init__(self, m, channels_last):
        super().__init__()
        self.channels_last = channels_last
        layers, c_in = [], 3
        for c in VGG16_CFG:
            if len(layers) > m["vgg_layer"]:
                break
            if c == 0:
                layers.append(nn.MaxPool2d(2, 2))
                continue
            c_out = c * m["vgg_width"] // 64
            conv = nn.Conv2d(c_in, c_out, 3, 1, 1)
            nn.init.kaiming_normal_(conv.weight, mode="fan_out", nonlinearity="relu")
            nn.init.zeros_(conv.bias)
            layers += [conv, nn.ReLU()]
            c_in = c_out
        self.features = nn.ModuleList(layers[:m["vgg_layer"] + 1])
        self.requires_grad_(False)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, images):
        x = (images - self.mean) / self.std
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        for layer in self.features:
            x = layer(x)
        return x


def build_nets(m, channels_last=False):
    return {
        "depth": MultiTaskDepthNet(m, channels_last),
        "pose": PoseNet(m, channels_last),
        "clear": ClearImageNet(m, channels_last),
        "disc": Discriminator(m, channels_last),
        "vgg": Vgg16Features(m, channels_last),
    }


def param_counts(nets):
    counts = {k: sum(p.numel() for p in n.parameters()) for k, n in nets.items()}
    counts["total"] = sum(counts.values())
    counts["trainable"] = sum(p.numel() for n in nets.values() for p in n.parameters()
                              if p.requires_grad)
    return counts

# ---------------------------------------------------------------------------------------------
# Geometry (crates/warp/src): SE(3), depth units, pyramid, reconstruction.
# ---------------------------------------------------------------------------------------------


def skew(w):
    wx, wy, wz = w[:, 0], w[:, 1], w[:, 2]
    z = torch.zeros_like(wx)
    return torch.stack([z, -wz, wy, wz, z, -wx, -wy, wx, z], 1).view(-1, 3, 3)


def rodrigues(w):
    theta2 = (w * w).sum(1, keepdim=True)
    small = theta2 < SMALL_ANGLE_SQ
    theta2_safe = torch.where(small, torch.ones_like(theta2), theta2)
    theta = theta2_safe.sqrt()
    a_exact = theta.sin() / theta
    half_sin = (theta * 0.5).sin()
    b_exact = half_sin * half_sin * 2.0 / theta2_safe
    theta4 = theta2 * theta2
    a_taylor = 1.0 - theta2 / 6.0 + theta4 / 120.0
    b_taylor = 0.5 - theta2 / 24.0 + theta4 / 720.0
    a = torch.where(small, a_taylor, a_exact).unsqueeze(2)
    b = torch.where(small, b_taylor, b_exact).unsqueeze(2)
    k = skew(w)
    eye = torch.eye(3, dtype=w.dtype, device=w.device).unsqueeze(0)
    return eye + a * k + b * k.bmm(k)


def rigid(r, t):
    b = r.shape[0]
    top = torch.cat([r, t.unsqueeze(2)], 2)
    bottom = torch.zeros(b, 1, 4, dtype=r.dtype, device=r.device)
    bottom[:, :, 3] = 1.0
    return torch.cat([top, bottom], 1)


def pose_vec_to_matrix(p):
    return rigid(rodrigues(p[:, :3]), p[:, 3:])


def invert(t):
    rt = t[:, :3, :3].transpose(1, 2)
    return rigid(rt, -rt.bmm(t[:, :3, 3:]).squeeze(2))


def warp_depth(disp, l):
    """`mean_normalised_depth` over groups of `l` frames (depth_unit = "snippet")."""
    inv = disp * (1.0 / MIN_DEPTH - 1.0 / MAX_DEPTH) + 1.0 / MAX_DEPTH
    n = inv.shape[0]
    mean = (inv.view(n // l, l, *inv.shape[1:]).mean(dim=(1, 2, 3, 4), keepdim=True)
            .expand(n // l, l, 1, 1, 1).reshape(n, 1, 1, 1))
    return (mean / inv) * MEAN_DEPTH


def area_down(x, h, w):
    """PyramidGrid::Centre::downsample (identity at the same size)."""
    return x if x.shape[-2:] == (h, w) else F.adaptive_avg_pool2d(x, (h, w))


def centre_up(x, h, w):
    """PyramidGrid::Centre::upsample (identity at the same size)."""
    if x.shape[-2:] == (h, w):
        return x
    return F.interpolate(x, size=(h, w), mode="bilinear", align_corners=False)


def level_intrinsics(k, f):
    """PyramidGrid::Centre::intrinsics: fx / f, (cx + 1/2) / f - 1/2 (affine_intrinsics)."""
    inv = 1.0 / f
    shift = inv * 0.5 - 0.5
    scale = torch.tensor([inv, inv, 1.0], dtype=k.dtype).view(1, 3, 1).to(k.device)
    off = torch.tensor([0, 0, shift, 0, 0, shift, 0, 0, 0], dtype=k.dtype).view(1, 3, 3)
    return k * scale + off.to(k.device)


def pixel_grid(h, w, like):
    u = torch.arange(w, dtype=like.dtype, device=like.device).view(1, w).expand(h, w)
    v = torch.arange(h, dtype=like.dtype, device=like.device).view(h, 1).expand(h, w)
    return torch.stack([u, v, torch.ones(h, w, dtype=like.dtype, device=like.device)], 0).view(3, h * w)


def reconstruct(src, depth, t_src_tgt, k):
    """Eq. 1 inverse warp (crates/warp/src/reconstruct.rs): (warped, valid)."""
    with torch.autocast(src.device.type, enabled=False):
        return _reconstruct(src.float(), depth.float(), t_src_tgt.float(), k.float())


def _reconstruct(src, depth, t, k):
    b, _, h, w = src.shape
    rays = torch.linalg.inv(k).matmul(pixel_grid(h, w, depth))
    points = rays * depth.view(b, 1, h * w)
    cam = t[:, :3, :3].matmul(points) + t[:, :3, 3:]
    z = cam[:, 2:3]
    pixels = k.matmul(cam)[:, :2] / z.clamp_min(MIN_PROJECTED_DEPTH)
    gx = pixels[:, 0:1] * (2.0 / (w - 1)) - 1.0
    gy = pixels[:, 1:2] * (2.0 / (h - 1)) - 1.0
    grid = torch.cat([gx, gy], 1).view(b, 2, h, w).permute(0, 2, 3, 1)
    warped = F.grid_sample(src, grid, mode="bilinear", padding_mode="border", align_corners=True)
    with torch.no_grad():
        u, v = pixels[:, 0:1], pixels[:, 1:2]
        tol = INSIDE_TOLERANCE_PX
        inside = (u >= -tol) & (u <= w - 1 + tol) & (v >= -tol) & (v <= h - 1 + tol)
        valid = (inside & (z > MIN_PROJECTED_DEPTH)).to(src.dtype).view(b, 1, h, w)
    return warped, valid

# ---------------------------------------------------------------------------------------------
# Losses (crates/losses/src, crates/haze/src)
# ---------------------------------------------------------------------------------------------

SSIM_C1, SSIM_C2 = 0.01 ** 2, 0.03 ** 2
SSIM_MODE = "pool"


def _reflect_pad_cat(t):
    def along(t, dim):
        n = t.shape[dim]
        return torch.cat([t.narrow(dim, 1, 1), t, t.narrow(dim, n - 2, 1)], dim)
    return along(along(t, 2), 3)


def _box_shifted(t):
    def ssum(t, dim):
        n = t.shape[dim] - 2
        return t.narrow(dim, 0, n) + t.narrow(dim, 1, n) + t.narrow(dim, 2, n)
    return ssum(ssum(t, 2), 3) * (1.0 / 9.0)


def ssim_map(x, y):
    if SSIM_MODE == "shifted":
        xp, yp, pool = _reflect_pad_cat(x), _reflect_pad_cat(y), _box_shifted
    else:
        xp, yp = F.pad(x, (1, 1, 1, 1), mode="reflect"), F.pad(y, (1, 1, 1, 1), mode="reflect")

        def pool(t):
            return F.avg_pool2d(t, 3, 1)
    mu_x, mu_y = pool(xp), pool(yp)
    mu_xx, mu_yy, mu_xy = mu_x * mu_x, mu_y * mu_y, mu_x * mu_y
    sigma_x = pool(xp * xp) - mu_xx
    sigma_y = pool(yp * yp) - mu_yy
    sigma_xy = pool(xp * yp) - mu_xy
    num = (mu_xy * 2.0 + SSIM_C1) * (sigma_xy * 2.0 + SSIM_C2)
    den = (mu_xx + mu_yy + SSIM_C1) * (sigma_x + sigma_y + SSIM_C2)
    return num / den


def error_map(pred, target, alpha):
    l1 = (pred - target).abs().mean(1, keepdim=True)
    dssim = ((1.0 - ssim_map(pred, target)) * 0.5).clamp(0.0, 1.0).mean(1, keepdim=True)
    return l1 * (1.0 - alpha) + dssim * alpha


def pixel_terms(target, views, reduction, alpha):
    """PixelLoss::terms with auto_mask on, no valid mask: (photometric, mask_reg).

    views: [(warped, explainability or None, unwarped source)].
    """
    errors, regs, identities = [], [], []
    for warped, mask, source in views:
        e = error_map(warped, target, alpha)
        if mask is not None:
            regs.append(-mask.clamp_min(MASK_LOG_EPS).log().mean())
            e = e * mask
        identities.append((error_map(source.detach(), target, alpha) + AUTO_MASK_TIE).detach())
        errors.append(e)
    if reduction == "mean":
        per_view = [torch.minimum(e, i).mean() for e, i in zip(errors, identities)]
        photometric = torch.stack(per_view).mean()
    else:  # "min": the identity errors join the per-pixel minimum
        values, _ = torch.stack(errors + identities).min(0)
        photometric = values.mean()
    mask_reg = torch.stack(regs).mean() if regs else target.new_zeros(())
    return photometric, mask_reg


def gradient_loss(pred, target):
    def grads(x):
        h, w = x.shape[-2:]
        return ((x.narrow(3, 2, w - 2) - x.narrow(3, 0, w - 2)) * 0.5,
                (x.narrow(2, 2, h - 2) - x.narrow(2, 0, h - 2)) * 0.5)
    (pdx, pdy), (tdx, tdy) = grads(pred), grads(target)
    return (pdx - tdx).abs().mean() + (pdy - tdy).abs().mean()


def edge_aware_smoothness(disp, image):
    d = disp / (disp.mean((2, 3), keepdim=True) + DISPARITY_MEAN_EPS)
    dx = lambda t: t[..., :, 1:] - t[..., :, :-1]  # noqa: E731
    dy = lambda t: t[..., 1:, :] - t[..., :-1, :]  # noqa: E731
    ix = dx(image).abs().mean(1, keepdim=True)
    iy = dy(image).abs().mean(1, keepdim=True)
    return (dx(d).abs() * (-ix).exp()).mean() + (dy(d).abs() * (-iy).exp()).mean()


def gray(x):
    return x[:, 0:1] * LUMA[0] + x[:, 1:2] * LUMA[1] + x[:, 2:3] * LUMA[2]


def dark_channel(image, patch):
    r = patch // 2
    k = 2 * r + 1
    neg = -image.amin(1, keepdim=True)
    rows = F.max_pool2d(neg, (k, 1), 1, (r, 0))
    return -F.max_pool2d(rows, (1, k), 1, (0, r))


def airlight_candidates(pixels):
    n = max(int(math.floor(pixels * AIRLIGHT_TOP_FRACTION)), 1)
    if n % 2 == 0:
        n = n + 1 if n < pixels else n - 1
    return min(n, pixels)


def estimate_airlight(image, patch):
    """AirlightMethod::Median: median grey value of the 0.1 % darkest-channel-brightest pixels."""
    b, _, h, w = image.shape
    image = image.detach()
    n = airlight_candidates(h * w)
    dark = dark_channel(image, patch).view(b, h * w)
    _, order = torch.sort(dark, dim=1, descending=True, stable=True)
    cand = order[:, :n]
    g = gray(image).view(b, h * w).gather(1, cand)
    _, by_gray = torch.sort(g, dim=1, descending=False, stable=True)
    slot = (n - 1) // 2
    pick = cand.gather(1, by_gray[:, slot:slot + 1])
    return image.view(b, 3, h * w).gather(2, pick.view(b, 1, 1).expand(b, 3, 1)).view(b, 3)


def _box_sum_dim(x, dim, r, n):
    c = x.cumsum(dim)
    c0 = torch.cat([torch.zeros_like(c.narrow(dim, 0, 1)), c], dim)
    i = torch.arange(n, device=x.device)
    hi, lo = (i + r + 1).clamp_max(n), (i - r).clamp_min(0)
    return c0.index_select(dim, hi) - c0.index_select(dim, lo), (hi - lo).to(x.dtype)


def box_filter(x, r):
    h, w = x.shape[-2:]
    wide = x.double() if x.dtype == torch.float32 else x
    sy, ny = _box_sum_dim(wide, 2, r, h)
    s, nx = _box_sum_dim(sy, 3, r, w)
    return (s / (ny.view(1, 1, h, 1) * nx.view(1, 1, 1, w))).to(x.dtype)


def guided_filter_gray(guide, src, r, eps):
    mean_p = box_filter(src, r)
    mean_i = box_filter(guide, r)
    var = box_filter(guide * guide, r) - mean_i * mean_i
    cov = box_filter(guide * src, r) - mean_i * mean_p
    a = cov / (var + eps)
    bb = mean_p - a * mean_i
    return box_filter(a, r) * guide + box_filter(bb, r)


def traditional_transmission(image, airlight):
    b = image.shape[0]
    a = airlight.view(b, 3, 1, 1).to(image.dtype)
    raw = dark_channel(image / a, HAZE["dark_patch"]) * (-HAZE["omega"]) + 1.0
    t = guided_filter_gray(gray(image), raw, HAZE["guided_radius"], HAZE["guided_eps"])
    return t.clamp(0.0, 1.0)


def mean_frobenius(x):
    return x.reshape(x.shape[0], -1).norm(2, dim=1).mean()

# ---------------------------------------------------------------------------------------------
# The step (apps/repro/src/train/cycle.rs)
# ---------------------------------------------------------------------------------------------


class Level:
    """levels.rs `Level` with full_resolution_scales on."""

    def __init__(self, frames, native_frames, k, disp, disp_native, masks):
        self.frames, self.native_frames, self.k = frames, native_frames, k
        self.disp, self.disp_native, self.masks_all = disp, disp_native, masks

    def dims(self):
        b, l, _, h, w = self.frames.shape
        return b, l, h, w

    def frames_of(self, first, count):
        b, _, h, w = self.dims()
        return self.frames[:, first:first + count].reshape(b * count, 3, h, w)

    def masks_of(self, first, count):
        b, _, h, w = self.dims()
        return self.masks_all[:, first:first + count].reshape(b * count, 1, h, w)

    def k_of(self, count):
        b = self.k.shape[0]
        return self.k.unsqueeze(1).expand(b, count, 3, 3).reshape(b * count, 3, 3)

    def depth_of(self, first, count):
        b, l, h, w = self.dims()
        depth = warp_depth(self.disp.reshape(b * l, 1, h, w), l).view(b, l, 1, h, w)
        return depth[:, first:first + count].reshape(b * count, 1, h, w)


def build_levels(frames, k, disparities, masks):
    b, l, _, h, w = frames.shape
    flat = frames.reshape(b * l, 3, h, w)
    levels = []
    for s, disp_native in enumerate(disparities):
        disp = centre_up(disp_native, h, w)
        hn, wn = disp_native.shape[-2:]
        native = area_down(flat, hn, wn)
        lvl_frames = native if (hn, wn) == (h, w) else area_down(flat, h, w)
        lvl_masks = centre_up(masks[s], h, w)
        levels.append(Level(lvl_frames.view(b, l, 3, h, w), native, level_intrinsics(k, 1),
                            disp.view(b, l, 1, h, w), disp_native, lvl_masks))
    return levels


def half_cycle(transforms, scales, reduction, alpha):
    """half.rs `half_cycle`: scales = [(target, depth, k, sources, masks)]."""
    phot, regs, grads, warped_all, valid_all = [], [], [], [], []
    for target, depth, k, sources, masks in scales:
        recs = [reconstruct(src, depth, t, k) for src, t in zip(sources, transforms)]
        views = [(wp, masks[j], sources[j]) for j, (wp, _) in enumerate(recs)]
        p, r = pixel_terms(target, views, reduction, alpha)
        phot.append(p)
        regs.append(r)
        per_view = [gradient_loss(wp, target) for wp, _ in recs]
        grads.append(per_view[0] if len(per_view) == 1 else torch.stack(per_view).mean())
        warped_all.append([wp for wp, _ in recs])
        valid_all.append([v for _, v in recs])
    mean = lambda v: torch.stack(v).mean()  # noqa: E731
    return dict(photometric=mean(phot), mask_reg=mean(regs), gradient=mean(grads),
                warped=warped_all, valid=valid_all)


class Twin:
    def __init__(self, args, device):
        self.args, self.device = args, device
        m = TINY_MODEL if args.tiny else PAPER_MODEL
        self.model_cfg = m
        torch.manual_seed(0)
        self.nets = build_nets(m, args.channels_last)
        for net in self.nets.values():
            net.to(device)
            if args.channels_last:
                net.to(memory_format=torch.channels_last)
        n = self.nets
        gen_params = (list(n["depth"].parameters()) + list(n["pose"].parameters())
                      + list(n["clear"].parameters()))
        self.gen_params = gen_params
        self.disc_params = list(n["disc"].parameters())
        self.opt_g = torch.optim.Adam(gen_params, lr=OPTIM["lr"], betas=OPTIM["betas"],
                                      eps=OPTIM["eps"], weight_decay=0.0)
        self.opt_d = torch.optim.Adam(self.disc_params, lr=OPTIM["disc_lr"],
                                      betas=OPTIM["betas"], eps=OPTIM["eps"], weight_decay=0.0)
        b, l, h, w = args.batch, args.snippet, args.height, args.width
        gen = torch.Generator().manual_seed(1)
        # The loader builds CPU tensors; Trainer::train_step moves them to the device every step.
        self.frames_cpu = torch.rand(b, l, 3, h, w, generator=gen)
        fx, fy = 718.856 * w / 1241.0, 718.856 * h / 376.0
        cx, cy = 607.19 * w / 1241.0, 185.22 * h / 376.0
        k = torch.tensor([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        self.k_cpu = k.unsqueeze(0).expand(b, 3, 3).contiguous()
        if device.type == "cuda":
            self.autocast = torch.autocast("cuda", dtype=torch.bfloat16,
                                           enabled=args.precision == "bf16")
        else:
            self.autocast = torch.autocast("cpu", dtype=torch.bfloat16,
                                           enabled=args.precision == "bf16")

    # -- generator_pass ------------------------------------------------------------------------
    def generator_pass(self, frames, k):
        a, n = self.args, self.nets
        alpha = LOSS["ssim_alpha"]
        b, l, _, h, w = frames.shape
        flat = frames.reshape(b * l, 3, h, w)
        # forward_pass
        disparities, transmissions = n["depth"](flat, True)
        poses_f, _, masks_f = n["pose"](frames, True)
        p_f = poses_f.reshape(b * (l - 1), 6)
        t_pairs = pose_vec_to_matrix(p_f).view(b, l - 1, 4, 4)
        levels = build_levels(frames, k, disparities, masks_f)
        # Arrangement::new(Target::Centre, l)
        first, count = (l - 1) // 2, 1
        sources = [(first - 1, True), (first + 1, False)]
        synth = 1
        pair = lambda src: min(first, src)  # noqa: E731

        def pairs_of(t, p):
            return t[:, p:p + count].reshape(b * count, *t.shape[2:])
        transforms = [invert(pairs_of(t_pairs, pair(s))) if inv else pairs_of(t_pairs, pair(s))
                      for s, inv in sources]
        fwd_scales = [(lv.frames_of(first, count), lv.depth_of(first, count), lv.k_of(count),
                       [lv.frames_of(s, count) for s, _ in sources],
                       [lv.masks_of(pair(s), count) for s, _ in sources]) for lv in levels]
        fwd = half_cycle(transforms, fwd_scales, "min", alpha)
        terms = dict(photometric=fwd["photometric"], mask_reg=fwd["mask_reg"],
                     gradient=fwd["gradient"])
        judged = [(levels[0].frames_of(first, count), fwd["warped"][0][synth],
                   fwd["valid"][0][synth])]
        # add_backward_half / backward_half / backward_pose (BackwardPoseInput::Pair, BN eval)
        cur = sources[synth][0]
        inputs = [wp[synth].detach() for wp in fwd["warped"]]
        target0 = levels[0].frames_of(cur, count)
        pairs = torch.stack([inputs[0], target0], 1)
        lstm_train = True if a.backward_lstm == "train" else False
        poses_b, _, masks_b = n["pose"](pairs, False, lstm_train=lstm_train)
        p_b = poses_b.reshape(-1, 6)
        t_b_inv = invert(pose_vec_to_matrix(p_b))
        bwd_scales = []
        for s, (lv, src) in enumerate(zip(levels, inputs)):
            hs, ws = src.shape[-2:]
            mask = centre_up(masks_b[s], hs, ws).reshape(-1, 1, hs, ws)
            bwd_scales.append((lv.frames_of(cur, count), lv.depth_of(cur, count).detach(),
                               lv.k_of(count), [src], [mask]))
        bwd = half_cycle([t_b_inv], bwd_scales, "mean", alpha)
        terms["photometric"] = terms["photometric"] + bwd["photometric"]
        terms["mask_reg"] = terms["mask_reg"] + bwd["mask_reg"]
        terms["gradient"] = terms["gradient"] + bwd["gradient"]
        p_f_cur = pairs_of(poses_f, pair(cur)).reshape(-1, 6)
        terms["cycle"] = (p_f_cur - p_b).norm(2, dim=-1).mean()
        judged.append((target0, bwd["warped"][0][0], bwd["valid"][0][0]))
        # judge: LSGAN generator term and L_per on both halves, at scale 0
        gan, per, d_pairs = None, None, []
        for real, fake, _valid in judged:
            g = ((n["disc"](fake, True) - 1.0) ** 2).mean()
            gan = g if gan is None else gan + g
            d_pairs.append((real, fake))
            p = ((n["vgg"](fake) - n["vgg"](real)) ** 2).mean()
            per = p if per is None else per + p
        terms["gan"], terms["perceptual"] = gan, per
        # smoothness (edge-aware, weight 1/2^s, mean over scales)
        terms["smoothness"] = torch.stack([
            edge_aware_smoothness(lv.disp_native, lv.native_frames) / (2 ** s)
            for s, lv in enumerate(levels)]).mean()
        # multitask_terms
        clear = n["clear"](flat, True)
        with torch.no_grad():
            airlight = estimate_airlight(flat, HAZE["dark_patch"]).clamp_min(1e-3)
            t_tra = traditional_transmission(flat, airlight)
        rec, aux = [], []
        a4 = airlight.view(-1, 3, 1, 1)
        for s, lv in enumerate(levels):
            t = transmissions[s]
            hs, ws = t.shape[-2:]
            hazy = clear[s] * t + a4 * (torch.ones_like(t) - t)
            rec.append(mean_frobenius(hazy - lv.native_frames))
            aux.append(mean_frobenius(t - area_down(t_tra, hs, ws).detach()))
        terms["rec"], terms["aux"] = torch.stack(rec).mean(), torch.stack(aux).mean()
        return terms, d_pairs

    @staticmethod
    def weighted_total(terms):
        weights = dict(cycle=LOSS["cycle"], photometric=LOSS["photometric"],
                       mask_reg=LOSS["photometric"] * LOSS["mask_reg"],
                       smoothness=LOSS["smoothness"], gan=LOSS["gan"], gradient=LOSS["gradient"],
                       perceptual=LOSS["perceptual"], rec=LOSS["rec"], aux=LOSS["aux"])
        total = None
        for name, w in weights.items():  # LossTerm::ALL order
            x = terms[name].float() * w
            total = x if total is None else total + x
        return total

    @staticmethod
    def grad_norm(params):
        grads = [p.grad for p in params if p.grad is not None]
        if not grads:
            return 0.0
        return torch.linalg.vector_norm(
            torch.stack(torch._foreach_norm(grads)).double()).item()

    # -- train_step ------------------------------------------------------------------------------
    def step(self):
        n = self.nets
        frames = self.frames_cpu.to(self.device)
        k = self.k_cpu.to(self.device)
        with self.autocast:
            terms, d_pairs = self.generator_pass(frames, k)
            total = self.weighted_total(terms)
        names = list(terms) + ["g_total"]
        read = torch.stack([terms[x].detach().float().reshape(()) for x in terms]
                           + [total.detach().reshape(())]).cpu().tolist()
        values = dict(zip(names, read))
        for name, v in values.items():
            if not math.isfinite(v):
                raise FloatingPointError(f"non-finite loss: term `{name}` = {v}")
        self.opt_g.zero_grad()
        total.backward()
        gn = self.grad_norm(self.gen_params)
        if not math.isfinite(gn):
            raise FloatingPointError(f"non-finite generator gradient norm {gn}")
        values["g_grad_norm"] = gn
        self.opt_d.zero_grad()  # also clears what the generator's backward left in D
        with self.autocast:
            d_loss, real_sum, fake_sum = None, 0.0, 0.0
            for real, fake in d_pairs:
                d_real = n["disc"](real, True).float()
                d_fake = n["disc"](fake.detach(), True).float()
                real_sum, fake_sum = real_sum + d_real.mean(), fake_sum + d_fake.mean()
                part = ((d_real - 1.0) ** 2).mean() + (d_fake ** 2).mean()
                d_loss = part if d_loss is None else d_loss + part
        kd = len(d_pairs)
        dv, dr, df = torch.stack([d_loss.detach(), real_sum.detach() / kd,
                                  fake_sum.detach() / kd]).cpu().tolist()
        if not math.isfinite(dv):
            raise FloatingPointError(f"non-finite d_loss {dv}")
        values.update(d_loss=dv, d_real=dr, d_fake=df)
        d_loss.backward()
        dn = self.grad_norm(self.disc_params)
        if not math.isfinite(dn):
            raise FloatingPointError(f"non-finite discriminator gradient norm {dn}")
        values["d_grad_norm"] = dn
        self.opt_g.step()
        self.opt_d.step()
        return values

# ---------------------------------------------------------------------------------------------
# Measurement
# ---------------------------------------------------------------------------------------------


def sync(device):
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def set_precision(precision, device):
    tf32 = precision in ("tf32", "bf16")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.backends.cuda.matmul.allow_tf32 = tf32
        torch.backends.cudnn.allow_tf32 = tf32
    if device.type == "cuda":
        torch.backends.cudnn.benchmark = True


def matmul_rates(device):
    on_cuda = device.type == "cuda"
    n, warm, iters = (8192, 3, 10) if on_cuda else (1024, 1, 3)
    saved = torch.backends.cuda.matmul.allow_tf32
    out = {"n": n, "iterations": iters}
    for name, dtype, tf32 in (("fp32", torch.float32, False), ("tf32", torch.float32, True),
                              ("bf16", torch.bfloat16, False)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.backends.cuda.matmul.allow_tf32 = tf32
        a = torch.randn(n, n, device=device, dtype=dtype)
        b = torch.randn(n, n, device=device, dtype=dtype)
        for _ in range(warm):
            a @ b
        sync(device)
        t0 = time.perf_counter()
        for _ in range(iters):
            a @ b
        sync(device)
        dt = time.perf_counter() - t0
        out[name] = 2.0 * n ** 3 * iters / dt / 1e12
        del a, b
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.backends.cuda.matmul.allow_tf32 = saved
    if not on_cuda:
        out["note"] = "CPU: the TF32 flag has no effect, fp32 and tf32 measure the same thing"
    return out


def lstm_flops(m, batch, snippet):
    """Analytic FLOPs of the BiLSTM per step (forward x 3 for forward + backward, both pose
    passes): per layer, direction and time step 2 * 4H * (in + H) * batch."""
    h, fd, layers = m["lstm_hidden"], m["pose_feature"], m["lstm_layers"]

    def fwd(b, t):
        total, d_in = 0, fd + 6
        for _ in range(layers):
            total += 2 * t * b * 2 * 4 * h * (d_in + h)
            d_in = 2 * h
        return total
    return 3 * (fwd(batch, snippet - 1) + fwd(batch, 1))


def count_flops(twin):
    from torch.utils.flop_counter import FlopCounterMode
    counter = FlopCounterMode(display=False)
    with counter:
        twin.step()
    sync(twin.device)
    by_op = {str(op): int(c) for op, c in counter.get_flop_counts().get("Global", {}).items()}
    return int(counter.get_total_flops()), by_op


def fail(message):
    """A one-line error on stderr, exit status 2 (as argparse's usage errors)."""
    print(f"twin_step.py: error: {message}", file=sys.stderr)
    sys.exit(2)


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", choices=["cuda", "cpu"], default=None,
                   help="default: cuda when available, else cpu")
    p.add_argument("--steps", type=int, default=20, help="timed steps (default 20)")
    p.add_argument("--warmup", type=int, default=5, help="untimed steps first (default 5)")
    p.add_argument("--height", type=int, default=None, help="default 128 (64 with --tiny)")
    p.add_argument("--width", type=int, default=None, help="default 416 (192 with --tiny)")
    p.add_argument("--batch", type=int, default=None, help="default 4 (2 with --tiny)")
    p.add_argument("--snippet", type=int, default=3, help="snippet length, odd >= 3 (default 3)")
    p.add_argument("--precision", choices=["fp32", "tf32", "bf16"], default="tf32",
                   help="fp32: TF32 off (cuBLAS and cuDNN); tf32: both on (default); bf16: "
                   "bfloat16 autocast of the forward and losses, TF32 on")
    p.add_argument("--channels-last", action="store_true")
    p.add_argument("--tiny", action="store_true", help="small nets and sizes (CPU self-test)")
    p.add_argument("--matmul", action="store_true", help="also measure the dense matmul rate")
    p.add_argument("--no-flops", action="store_true", help="skip the FlopCounterMode step")
    p.add_argument("--params-only", action="store_true",
                   help="build the nets (on the meta device), print parameter counts, exit")
    p.add_argument("--ssim", choices=["pool", "shifted"], default="pool",
                   help="SSIM windows: avg_pool2d (default) or Rust's shifted sums")
    p.add_argument("--backward-lstm", choices=["train", "eval"], default="train",
                   help="LSTM mode in the backward pose pass (eval = Rust's call; fails on cuDNN)")
    p.add_argument("--json", metavar="PATH", help="write every figure as one JSON object")
    a = p.parse_args(argv)
    a.height = a.height if a.height is not None else (64 if a.tiny else 128)
    a.width = a.width if a.width is not None else (192 if a.tiny else 416)
    a.batch = a.batch if a.batch is not None else (2 if a.tiny else 4)
    for name in ("height", "width"):
        v = getattr(a, name)
        if v <= 0 or v % 32 != 0:
            fail(f"--{name} must be a positive multiple of 32 (the encoder stride), got {v}")
    if a.batch < 1:
        fail(f"--batch must be >= 1, got {a.batch}")
    if a.snippet < 3 or a.snippet % 2 == 0:
        fail(f"--snippet must be odd and >= 3 (recipe.target = \"centre\"), got {a.snippet}")
    if a.steps < 1:
        fail(f"--steps must be >= 1, got {a.steps}")
    if a.warmup < 0:
        fail(f"--warmup must be >= 0, got {a.warmup}")
    if a.device == "cuda" and not torch.cuda.is_available():
        fail(f"--device cuda: CUDA is not available to this torch ({torch.__version__})")
    if a.device is None:
        a.device = "cuda" if torch.cuda.is_available() else "cpu"
    return a


def write_json(path, obj):
    tmp = path + ".tmp"
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=2, sort_keys=False)
        f.write("\n")
    os.replace(tmp, path)


def fmt_count(n):
    return f"{n:,}"


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    global SSIM_MODE
    SSIM_MODE = args.ssim
    m = TINY_MODEL if args.tiny else PAPER_MODEL
    if args.params_only:
        with torch.device("meta"):
            counts = param_counts(build_nets(m))
        result = {"params": counts, "model": m}
        if not args.tiny:
            result["rust_params"] = RUST_PARAMS_PAPER
            result["params_match_rust"] = {k: counts[k] == v for k, v in RUST_PARAMS_PAPER.items()}
        for k, v in counts.items():
            ref = RUST_PARAMS_PAPER.get(k) if not args.tiny else None
            tag = "" if ref is None else ("  (= Rust)" if ref == v else f"  (Rust {fmt_count(ref)})")
            print(f"{k:>10}: {fmt_count(v)}{tag}")
        if args.json:
            write_json(args.json, result)
        return 0

    device = torch.device(args.device)
    set_precision(args.precision, device)
    t_build = time.perf_counter()
    twin = Twin(args, device)
    build_s = time.perf_counter() - t_build
    counts = param_counts(twin.nets)
    frames_per_step = args.batch * args.snippet
    step_times, values = [], {}
    for _ in range(args.warmup):
        values = twin.step()
    sync(device)
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    for _ in range(args.steps):
        sync(device)
        t0 = time.perf_counter()
        values = twin.step()
        sync(device)
        step_times.append(time.perf_counter() - t0)
    median = statistics.median(step_times)
    mean = statistics.fmean(step_times)
    peak = torch.cuda.max_memory_allocated(device) if device.type == "cuda" else None
    flops, by_op = (None, {}) if args.no_flops else count_flops(twin)
    lstm = lstm_flops(m, args.batch, args.snippet)
    flops_all = flops + lstm if flops else None
    rate = flops_all / median / 1e12 if flops else None
    mm = matmul_rates(device) if args.matmul else None
    dev_name = torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"
    result = {
        "script": "scripts/twin_step.py",
        "torch": torch.__version__,
        "cuda": torch.version.cuda,
        "cudnn": torch.backends.cudnn.version() if torch.backends.cudnn.is_available() else None,
        "device": args.device,
        "device_name": dev_name,
        "cpu_threads": torch.get_num_threads(),
        "config": {"tiny": args.tiny, "height": args.height, "width": args.width,
                   "batch": args.batch, "snippet": args.snippet, "precision": args.precision,
                   "channels_last": args.channels_last, "ssim": args.ssim,
                   "backward_lstm": args.backward_lstm, "cudnn_benchmark":
                   bool(torch.backends.cudnn.benchmark),
                   "allow_tf32_matmul": bool(torch.backends.cuda.matmul.allow_tf32),
                   "allow_tf32_cudnn": bool(torch.backends.cudnn.allow_tf32), "model": m},
        "params": counts,
        "build_s": build_s,
        "warmup_steps": args.warmup,
        "timed_steps": args.steps,
        "step_seconds": step_times,
        "step_seconds_median": median,
        "step_seconds_mean": mean,
        "step_seconds_min": min(step_times),
        "frames_per_step": frames_per_step,
        "frames_per_s": frames_per_step / median,
        "peak_memory_bytes": peak,
        "flops_counted": flops,
        "flops_by_op": by_op,
        "lstm_flops_analytic": lstm,
        "flops_per_step": flops_all,
        "achieved_tflops": rate,
        "matmul_tflops": mm,
        "losses_last_step": values,
    }
    if not args.tiny:
        result["rust_params"] = RUST_PARAMS_PAPER
    if mm and rate:
        result["matmul_over_achieved"] = mm[args.precision] / rate

    print(f"twin_step: {dev_name}, torch {torch.__version__}, "
          f"{'tiny' if args.tiny else 'paper-size'} nets, {args.batch}x{args.snippet} frames "
          f"{args.height}x{args.width}, {args.precision}{', channels_last' if args.channels_last else ''}")
    print("  params: " + ", ".join(f"{k} {fmt_count(v)}" for k, v in counts.items()))
    print(f"  step: median {median * 1e3:.1f} ms, mean {mean * 1e3:.1f} ms, min "
          f"{min(step_times) * 1e3:.1f} ms over {args.steps} (after {args.warmup} warm-up); "
          f"{frames_per_step / median:.2f} frames/s")
    if peak is not None:
        print(f"  peak GPU memory: {peak / 2 ** 30:.2f} GiB")
    if flops:
        print(f"  FLOPs/step: {flops_all / 1e12:.4f} TFLOP ({flops / 1e12:.4f} counted + BiLSTM "
              f"{lstm / 1e9:.3f} GFLOP analytic); achieved {rate:.3f} TFLOP/s at the median step")
    if mm:
        print(f"  matmul n={mm['n']}: fp32 {mm['fp32']:.2f}, tf32 {mm['tf32']:.2f}, "
              f"bf16 {mm['bf16']:.2f} TFLOP/s"
              + (f"; matmul/achieved ({args.precision}) = {result['matmul_over_achieved']:.2f}x"
                 if "matmul_over_achieved" in result else ""))
    print("  last step: " + ", ".join(f"{k} {v:.4g}" for k, v in values.items()))
    if args.json:
        write_json(args.json, result)
        print(f"  wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
