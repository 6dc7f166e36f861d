"""Photometric residual of a rendered world under its true motion.

Usage: .venv/bin/python scripts/warp_residual.py WORLD [WORLD ...] [--sequences 00,09] [--every 3]

For every `--every`-th pair (t, t+1) of each sequence, frame t+1's clear image (`image_2_clear`) is
warped into frame t with frame t's depth PNG and the true relative pose inv(P_{t+1}) P_t (bilinear,
pixels that project outside frame t+1 left out; sky at 1e4 m). Prints, per world, the mean over the
pairs of the median |difference| (mean over the channels) of the valid pixels: what the
self-supervised photometric loss sees when depth and pose are exact (docs/SYNTH.md, "Speed").
"""
import argparse, glob
import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image


def rgb(path):
    a = np.asarray(Image.open(path), dtype=np.float32) / 255.0
    return torch.from_numpy(a).permute(2, 0, 1)[None]


def depth(path):
    d = np.asarray(Image.open(path), dtype=np.float64) / 256.0
    d[d == 0] = 1e4
    return d


def homogeneous(row):
    m = np.eye(4)
    m[:3] = np.asarray(row).reshape(3, 4)
    return m


def pair_residual(root, seq, k_mat, poses, t):
    tgt = rgb(f"{root}/sequences/{seq}/image_2_clear/{t:06d}.png")
    src = rgb(f"{root}/sequences/{seq}/image_2_clear/{t + 1:06d}.png")
    d = depth(f"{root}/sequences/{seq}/depth/{t:06d}.png")
    h, w = d.shape
    rel = np.linalg.inv(homogeneous(poses[t + 1])) @ homogeneous(poses[t])
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    pix = np.stack([u.ravel(), v.ravel(), np.ones(h * w)])
    cam = (np.linalg.inv(k_mat) @ pix) * d.ravel()
    q = k_mat @ (rel[:3, :3] @ cam + rel[:3, 3:])
    z = q[2]
    x, y = q[0] / z, q[1] / z
    valid = (z > 0) & (x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1)
    grid = np.stack([2 * x / (w - 1) - 1, 2 * y / (h - 1) - 1], -1).reshape(1, h, w, 2)
    warped = F.grid_sample(src, torch.from_numpy(grid).float(), mode="bilinear", align_corners=True)
    err = (warped - tgt).abs().mean(1).reshape(-1).numpy()
    return float(np.median(err[valid]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("worlds", nargs="+")
    ap.add_argument("--sequences", default="00,09")
    ap.add_argument("--every", type=int, default=3)
    a = ap.parse_args()
    for root in a.worlds:
        res = []
        for seq in a.sequences.split(","):
            poses = np.loadtxt(f"{root}/poses/{seq}.txt")
            p2 = next(l for l in open(f"{root}/sequences/{seq}/calib.txt") if l.startswith("P2:"))
            k_mat = np.array(p2.split()[1:], dtype=np.float64).reshape(3, 4)[:, :3]
            n = len(glob.glob(f"{root}/sequences/{seq}/depth/*.png"))
            res += [pair_residual(root, seq, k_mat, poses, t) for t in range(0, n - 1, a.every)]
        print(f"{root}: {len(res)} pairs, mean of the median residuals {np.mean(res):.5f}")


if __name__ == "__main__":
    main()
