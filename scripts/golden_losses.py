#!/usr/bin/env python3
"""Golden values for fogvo-losses, from an independent PyTorch implementation (float64).

Writes crates/losses/testdata/goldens.json: the random inputs and every loss computed on them.
The Rust unit test `tests::golden` recomputes them with fogvo-losses and compares (1e-9).

The implementations below are written from the definitions (monodepth2's SSIM and smoothness,
SfMLearner's explainability regulariser, LSGAN, DESIGN.md's Eq. 5-12), not translated from the
Rust code: box filters are convolutions with a 3x3 kernel of 1/9, image gradients are convolutions
with [-1/2, 0, 1/2], padding is F.pad(mode="reflect").

Run once with the project's venv:  .venv/bin/python scripts/golden_losses.py
"""
import json
import os
import sys

import torch
import torch.nn.functional as F

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "crates", "losses", "testdata", "goldens.json")
C1, C2, ALPHA = 0.01 ** 2, 0.03 ** 2, 0.85
B, C, H, W = 2, 3, 6, 7


def box3(x):
    c = x.shape[1]
    k = torch.full((c, 1, 3, 3), 1.0 / 9.0, dtype=x.dtype)
    return F.conv2d(F.pad(x, (1, 1, 1, 1), mode="reflect"), k, groups=c)


def ssim(x, y):
    mx, my = box3(x), box3(y)
    vx = box3(x * x) - mx * mx
    vy = box3(y * y) - my * my
    cxy = box3(x * y) - mx * my
    return ((2 * mx * my + C1) * (2 * cxy + C2)) / ((mx ** 2 + my ** 2 + C1) * (vx + vy + C2))


def masked_mean(v, m=None):
    if m is None:
        return v.mean()
    m = m.expand_as(v)
    return (v * m).sum() / m.sum()


def pe(p, t, a=ALPHA):
    dssim = torch.clamp((1 - ssim(p, t)) / 2, 0, 1)
    return (1 - a) * (p - t).abs().mean(1, keepdim=True) + a * dssim.mean(1, keepdim=True)


def mask_reg(m):
    return F.binary_cross_entropy(m, torch.ones_like(m))


def smoothness(disp, img, m=None):
    d = disp / (disp.mean((2, 3), keepdim=True) + 1e-7)
    gdx = (d[..., :, 1:] - d[..., :, :-1]).abs()
    gdy = (d[..., 1:, :] - d[..., :-1, :]).abs()
    gix = (img[..., :, 1:] - img[..., :, :-1]).abs().mean(1, keepdim=True)
    giy = (img[..., 1:, :] - img[..., :-1, :]).abs().mean(1, keepdim=True)
    sx, sy = gdx * torch.exp(-gix), gdy * torch.exp(-giy)
    if m is None:
        return sx.mean() + sy.mean()
    return masked_mean(sx, m[..., :, 1:] * m[..., :, :-1]) + masked_mean(sy, m[..., 1:, :] * m[..., :-1, :])


def central(img):
    c = img.shape[1]
    k = torch.tensor([-0.5, 0.0, 0.5], dtype=img.dtype)
    kx = k.view(1, 1, 1, 3).repeat(c, 1, 1, 1)
    ky = k.view(1, 1, 3, 1).repeat(c, 1, 1, 1)
    return F.conv2d(img, kx, groups=c), F.conv2d(img, ky, groups=c)


def gradient(p, t, m=None):
    px, py = central(p)
    tx, ty = central(t)
    if m is None:
        return (px - tx).abs().mean() + (py - ty).abs().mean()
    mx = m[..., :, 2:] * m[..., :, :-2]
    my = m[..., 2:, :] * m[..., :-2, :]
    return masked_mean((px - tx).abs(), mx) + masked_mean((py - ty).abs(), my)


def perceptual(p, t, m=None):
    fp, ft = F.avg_pool2d(p, 2), F.avg_pool2d(t, 2)
    sq = (fp - ft) ** 2
    if m is None:
        return sq.mean()
    return masked_mean(sq, F.adaptive_avg_pool2d(m, sq.shape[-2:]))


def pixel_mean(target, views):
    per = [masked_mean(e * m, v) for (e, v, m) in [(pe(w, target), v, m) for (w, v, m) in views]]
    reg = torch.stack([mask_reg(m) for (_, _, m) in views]).mean()
    return torch.stack(per).mean(), reg


def pixel_min(target, views):
    errs = torch.stack([torch.where(v > 0, pe(w, target) * m, torch.full_like(v, float("inf"))) for (w, v, m) in views])
    seen = torch.stack([v for (_, v, _) in views]).amax(0)
    best = errs.amin(0)
    best = torch.where(seen > 0, best, torch.zeros_like(best))
    reg = torch.stack([mask_reg(m) for (_, _, m) in views]).mean()
    return masked_mean(best, seen), reg


def enc(t):
    return {"shape": list(t.shape), "data": [float(v) for v in t.reshape(-1).tolist()]}


def main():
    g = torch.Generator().manual_seed(20261213)
    r = lambda *s: torch.rand(*s, generator=g, dtype=torch.float64)
    target = r(B, C, H, W)
    pred = (0.6 * target + 0.4 * r(B, C, H, W)).clamp(0, 1)
    pred2 = (0.5 * target + 0.5 * r(B, C, H, W)).clamp(0, 1)
    valid = (r(B, 1, H, W) > 0.25).double()
    valid2 = (r(B, 1, H, W) > 0.25).double()
    expl = 0.05 + 0.9 * r(B, 1, H, W)
    expl2 = 0.05 + 0.9 * r(B, 1, H, W)
    disp = 0.1 + 0.5 * r(B, 1, H, W)
    d_real = torch.randn(B, 1, generator=g, dtype=torch.float64)
    d_fake = torch.randn(B, 1, generator=g, dtype=torch.float64)
    p_f = 0.1 * torch.randn(B, 6, generator=g, dtype=torch.float64)
    p_b = 0.1 * torch.randn(B, 6, generator=g, dtype=torch.float64)
    views = [(pred, valid, expl), (pred2, valid2, expl2)]
    photo_mean, reg = pixel_mean(target, views)
    photo_min, _ = pixel_min(target, views)
    out = {
        "ssim_map": enc(ssim(pred, target)),
        "ssim_loss": float(torch.clamp((1 - ssim(pred, target)) / 2, 0, 1).mean()),
        "ssim_loss_masked": float(masked_mean(torch.clamp((1 - ssim(pred, target)) / 2, 0, 1), valid)),
        "photometric_error_map": enc(pe(pred, target)),
        "photometric_loss_masked": float(masked_mean(pe(pred, target), valid)),
        "explainability_regularization": float(mask_reg(expl)),
        "pixel_loss_mean_photometric": float(photo_mean),
        "pixel_loss_min_photometric": float(photo_min),
        "pixel_loss_mask_reg": float(reg),
        "pixel_loss_mean_total": float(photo_mean + 0.2 * reg),
        "smoothness": float(smoothness(disp, target)),
        "smoothness_masked": float(smoothness(disp, target, valid)),
        "lsgan_discriminator": float(((d_real - 1) ** 2).mean() + (d_fake ** 2).mean()),
        "lsgan_generator": float(((d_fake - 1) ** 2).mean()),
        "pose_cycle": float(torch.linalg.vector_norm(p_f - p_b, dim=-1).mean()),
        "gradient_loss": float(gradient(pred, target)),
        "gradient_loss_masked": float(gradient(pred, target, valid)),
        "perceptual_avgpool2": float(perceptual(pred, target)),
        "perceptual_avgpool2_masked": float(perceptual(pred, target, valid)),
    }
    inputs = {
        "target": target, "pred": pred, "pred2": pred2, "valid": valid, "valid2": valid2,
        "expl": expl, "expl2": expl2, "disp": disp, "d_real": d_real, "d_fake": d_fake, "p_f": p_f, "p_b": p_b,
    }
    doc = {
        "generator": "scripts/golden_losses.py",
        "torch": torch.__version__,
        "alpha": ALPHA,
        "mask_reg_weight": 0.2,
        "inputs": {k: enc(v) for k, v in inputs.items()},
        "outputs": out,
    }
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    tmp = OUT + ".tmp"
    with open(tmp, "w") as f:
        json.dump(doc, f, indent=1)
    os.replace(tmp, OUT)
    print(f"wrote {os.path.normpath(OUT)} ({len(out)} outputs)", file=sys.stderr)


if __name__ == "__main__":
    main()
