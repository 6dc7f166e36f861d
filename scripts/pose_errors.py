"""Per-pair motion errors of predicted 5-frame snippets against their ground truth.

Usage: .venv/bin/python scripts/pose_errors.py RUN/eval/pose [...]
(any folder with XX/pred_snippets and XX/gt_snippets, as `repro eval pose` writes them).

For every pair of every snippet whose ground-truth steps are all >= 0.3 m it prints, per sequence:
heading error (direction of travel in the x-z plane, predicted minus true, degrees), vertical error (the
travel direction's angle above the x-z plane, atan2(t_y, |t_xz|), predicted minus true, degrees), yaw
error (rotation about the camera's y axis, degrees), and the in-snippet speed error (RMS of each pair's
length ratio to the truth, divided by its snippet's mean ratio, minus 1: what the snippet ATE's one scale
cannot absorb). The "cv" line scores the sequence's own mean ground-truth pair the same way (an
optimistic constant velocity, for reference).
"""
import glob
import os
import sys

import numpy as np


def quat2mat(q):
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def read(path):
    """A TUM-format snippet (time tx ty tz qx qy qz qw per line) as 4x4 poses."""
    poses = []
    for r in np.atleast_2d(np.loadtxt(path)):
        T = np.eye(4)
        T[:3, :3] = quat2mat(r[4:8])
        T[:3, 3] = r[1:4]
        poses.append(T)
    return poses


def pairs(poses):
    """The snippet's consecutive relative motions T_i^-1 T_(i+1)."""
    return [np.linalg.inv(poses[i]) @ poses[i + 1] for i in range(len(poses) - 1)]


def yaw(R):
    return np.degrees(np.arctan2(R[0, 2], R[2, 2]))


def heading(t):
    return np.degrees(np.arctan2(t[0], t[2]))


def vertical(t):
    return np.degrees(np.arctan2(t[1], np.hypot(t[0], t[2])))


def snippets(folder):
    """(sequence, [predicted pairs per snippet], [ground-truth pairs per snippet]) per sequence."""
    for seq in sorted(glob.glob(os.path.join(folder, '*/pred_snippets'))):
        names = sorted(os.listdir(seq))
        pred = [pairs(read(os.path.join(seq, f))) for f in names]
        gt = [pairs(read(os.path.join(seq, '..', 'gt_snippets', f))) for f in names]
        yield seq.split('/')[-2], pred, gt


def stats(P, G):
    h, v, w, sp = [], [], [], []
    for ps, gs in zip(P, G):
        n = [np.linalg.norm(g[:3, 3]) for g in gs]
        if min(n) < 0.3:
            continue
        r = np.array([np.linalg.norm(p[:3, 3]) for p in ps]) / np.array(n)
        sp += list(r / r.mean() - 1)
        for p, g in zip(ps, gs):
            h.append(heading(p[:3, 3]) - heading(g[:3, 3]))
            v.append(vertical(p[:3, 3]) - vertical(g[:3, 3]))
            w.append(yaw(p[:3, :3]) - yaw(g[:3, :3]))
    h, v, w, sp = map(np.array, (h, v, w, sp))
    return (f"heading {h.mean():+.2f}±{h.std():.2f}° vertical {v.mean():+.2f}±{v.std():.2f}° "
            f"yaw {w.mean():+.3f}±{w.std():.3f}° in-snippet speed {np.sqrt((sp ** 2).mean()):.3f}")


def constant_velocity(G):
    """The sequence's own mean ground-truth pair, as one motion per pair of every snippet."""
    every = [g for gs in G for g in gs]
    t = np.mean([g[:3, 3] for g in every], 0)
    a = np.radians(np.mean([yaw(g[:3, :3]) for g in every]))
    c = np.eye(4)
    c[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    c[:3, 3] = t
    return [[c] * len(gs) for gs in G]


def main(folders):
    for d in folders:
        for seq, P, G in snippets(d):
            print(f"{seq}: net  {stats(P, G)}\n    cv   {stats(constant_velocity(G), G)}")


if __name__ == '__main__':
    main(sys.argv[1:])
