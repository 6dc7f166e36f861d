"""How much the photometric error of a world's frames rises when the pose is wrong in size or heading.

Usage: .venv/bin/python scripts/pose_sensitivity.py DATA SEQ [CAMERA [EVERY]]
(DATA as `repro synth` writes it: poses/SEQ.txt, sequences/SEQ/{calib.txt, CAMERA/, depth/}; CAMERA defaults
to image_2, the foggy frames; every EVERY-th pair, default 10.)

For each pair (t, t+1) the source I_{t+1} is warped into frame t with the ground-truth depth D_t, the
intrinsics of P2 and the true motion T = P_{t+1}^-1 P_t (camera t to camera t+1), bilinear with border
padding, and the mean over the pixels that land inside the source of the per-pixel error
0.85 (1 - SSIM) / 2 + 0.15 |I_t - warped| (3x3 SSIM with reflection padding, the trainer's Eq. 5) is
taken. The same is done with T's translation scaled by s, with the translation turned about the camera's
y axis by a heading offset, and with no motion. Printed: the median and 10th percentile over the pairs of
each case's error over the exact pose's. Sky (depth 0 in the PNG) is put at 1000 m.

A last line gives the true optical flow's size on the grid of the pose net's flow features
(`fogvo_nets::cell_flow`: 4 x 12 cells): the median over the pairs of each cell row's median flow
magnitude in input pixels, and the share of cells (and of the bottom row's) whose median exceeds the
features' clamp of 8 input pixels (FLOW_CLAMP 4 x FLOW_UNIT 2).
"""
import sys

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image
root, seq = sys.argv[1], sys.argv[2]
cam = sys.argv[3] if len(sys.argv) > 3 else 'image_2'
def load_poses(p):
    r = np.loadtxt(p).reshape(-1, 3, 4); P = np.tile(np.eye(4), (len(r), 1, 1)); P[:, :3, :] = r; return P
P = load_poses(f'{root}/poses/{seq}.txt')
calib = open(f'{root}/sequences/{seq}/calib.txt').read().split('\n')[2].split()[1:]
K = np.array(calib, float).reshape(3, 4)[:, :3]
def img(i): return torch.tensor(np.array(Image.open(f'{root}/sequences/{seq}/{cam}/{i:06d}.png').convert('RGB')), dtype=torch.float32).permute(2, 0, 1)[None] / 255
def dep(i):
    d = np.array(Image.open(f'{root}/sequences/{seq}/depth/{i:06d}.png')).astype(np.float64) / 256; d[d == 0] = 1000; return torch.tensor(d, dtype=torch.float64)
def ssim(x, y):
    C1, C2 = 0.01 ** 2, 0.03 ** 2
    p = lambda t: F.avg_pool2d(F.pad(t, (1, 1, 1, 1), mode='reflect'), 3, 1)
    mx, my = p(x), p(y); sx = p(x * x) - mx ** 2; sy = p(y * y) - my ** 2; sxy = p(x * y) - mx * my
    return ((2 * mx * my + C1) * (2 * sxy + C2)) / ((mx ** 2 + my ** 2 + C1) * (sx + sy + C2))
def err(tgt, src, D, T):
    h, w = D.shape
    v, u = torch.meshgrid(torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64), indexing='ij')
    Kt = torch.tensor(K); pix = torch.stack([u, v, torch.ones_like(u)], 0).reshape(3, -1)
    X = torch.linalg.inv(Kt) @ pix * D.reshape(1, -1)
    Tt = torch.tensor(T); Xs = Tt[:3, :3] @ X + Tt[:3, 3:4]
    q = Kt @ Xs; us, vs = q[0] / q[2], q[1] / q[2]
    grid = torch.stack([2 * us / (w - 1) - 1, 2 * vs / (h - 1) - 1], -1).reshape(1, h, w, 2).float()
    valid = ((grid.abs() <= 1).all(-1) & (q[2].reshape(1, h, w) > 0)).float()
    warped = F.grid_sample(src, grid, padding_mode='border', align_corners=True)
    e = 0.85 * ((1 - ssim(tgt, warped)) / 2).clamp(0, 1).mean(1) + 0.15 * (tgt - warped).abs().mean(1)
    return float((e * valid).sum() / valid.sum())
def flow_cells(D, T):
    """Median true flow magnitude (px) of each of the 4 x 12 cells, (4, 12)."""
    h, w = D.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    X = np.linalg.inv(K) @ np.stack([u.ravel(), v.ravel(), np.ones(h * w)]) * D.numpy().ravel()
    q = K @ (T[:3, :3] @ X + T[:3, 3:4])
    f = np.hypot(q[0] / q[2] - u.ravel(), q[1] / q[2] - v.ravel()).reshape(h, w)
    rows, cols = np.linspace(0, h, 5).astype(int), np.linspace(0, w, 13).astype(int)
    return np.array([[np.median(f[rows[i]:rows[i + 1], cols[j]:cols[j + 1]]) for j in range(12)] for i in range(4)])


def heading(T, deg):
    a = np.radians(deg); R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]); T = T.copy(); T[:3, 3] = R @ T[:3, 3]; return T
def scaled(T, s): T = T.copy(); T[:3, 3] *= s; return T
cases = [('scale 0.7', lambda T: scaled(T, 0.7)), ('scale 0.85', lambda T: scaled(T, 0.85)), ('scale 1.15', lambda T: scaled(T, 1.15)), ('scale 1.3', lambda T: scaled(T, 1.3)),
         ('heading +1 deg', lambda T: heading(T, 1)), ('heading -1 deg', lambda T: heading(T, -1)), ('heading +2 deg', lambda T: heading(T, 2)), ('no motion', lambda T: np.eye(4))]
rows = {c: [] for c, _ in cases}
cells = []
frames = range(0, len(P) - 1, int(sys.argv[4]) if len(sys.argv) > 4 else 10)
for t in frames:
    tgt, src, D = img(t), img(t + 1), dep(t)
    T = np.linalg.inv(P[t + 1]) @ P[t]  # camera t -> camera t+1 coordinates
    e0 = err(tgt, src, D, T)
    cells.append(flow_cells(D, T))
    for c, f in cases: rows[c].append(err(tgt, src, D, f(T)) / e0)
print(f'{root} {seq} {cam}: {len(frames)} pairs; error relative to the exact pose (median, 10th percentile):')
for c, _ in cases: print(f'  {c}: {np.median(rows[c]):.3f} ({np.percentile(rows[c], 10):.3f})')
m = np.array(cells)
print('  true flow per cell row, top to bottom (px):', ' / '.join(f'{np.median(m[:, i, :]):.1f}' for i in range(4)),
      f'; cells over the 8 px clamp: {(m > 8).mean():.2f} (bottom row {(m[:, 3, :] > 8).mean():.2f})')
