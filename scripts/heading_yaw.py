"""How a run's direction of travel follows its own yaw, against the ground truth.

Usage: .venv/bin/python scripts/heading_yaw.py RUN/eval/pose DATA/poses [SEQ ...]
(RUN/eval/pose as `repro eval pose` writes it: one KITTI pose file SEQ.txt per sequence; DATA/poses holds
the ground truth of the same frames; SEQ defaults to 09 10).

For the frame-to-frame motions T_i^-1 T_i+1 of both trajectories it prints, per sequence: the correlation
of predicted and true yaw (rotation about the camera's y axis) and heading (direction of travel in the
x-z plane, atan2(t_x, t_z)), the least-squares factor k of heading = k * yaw for the prediction (with the
correlation of its heading and yaw) and for the truth, and the standard deviation of the heading error in
degrees. A factor equal for every sequence with a correlation of 1.00 says the network infers the heading
from its yaw instead of observing the sideways motion (docs/RESULTS.md sections D and E).

A second line per sequence is about the size of the translation: the correlation of predicted and true
speed (|t| per frame), each speed's coefficient of variation (std / mean), the true mean speed, and the lever L of
t_x = L * yaw (least squares, metres) for the truth and for the prediction with its speeds rescaled to
the truth's mean. A car's camera ahead of its rear axle moves sideways by about L * yaw whatever the
speed, so the true heading / yaw is about L / |t|: a network that does not see its speed cannot get
the heading right (docs/RESULTS.md section F).
"""
import sys

import numpy as np


def load(path):
    rows = np.loadtxt(path).reshape(-1, 3, 4)
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    poses[:, :3, :] = rows
    return poses


def motions(poses):
    """Yaw, heading and translation of the frame-to-frame motions T_i^-1 T_i+1."""
    rel = np.linalg.inv(poses[:-1]) @ poses[1:]
    yaw = np.arctan2(rel[:, 0, 2], rel[:, 2, 2])
    t = rel[:, :3, 3]
    return yaw, np.arctan2(t[:, 0], t[:, 2]), t


def main(argv):
    if len(argv) < 3:
        sys.exit(__doc__)
    pred_dir, gt_dir, seqs = argv[1], argv[2], argv[3:] or ["09", "10"]
    for seq in seqs:
        pred = load(f"{pred_dir}/{seq}.txt")
        gt = load(f"{gt_dir}/{seq}.txt")[: len(pred)]
        if len(gt) != len(pred):
            sys.exit(f"{gt_dir}/{seq}.txt has {len(gt)} poses, fewer than the prediction's {len(pred)}")
        yp, hp, tp = motions(pred)
        yg, hg, tg = motions(gt)

        def factor(y, h):
            return float(y @ h / (y @ y))

        def corr(a, b):
            return float(np.corrcoef(a, b)[0, 1])

        print(
            f"{seq}: yaw corr {corr(yp, yg):.2f}, heading corr {corr(hp, hg):.2f}, "
            f"predicted k {factor(yp, hp):.2f} (corr {corr(yp, hp):.2f}), true k {factor(yg, hg):.2f}, "
            f"heading error std {np.degrees((hp - hg).std()):.2f} deg"
        )
        sp, sg = np.linalg.norm(tp, axis=1), np.linalg.norm(tg, axis=1)
        tp = tp * (sg.mean() / sp.mean())
        print(
            f"    speed corr {corr(sp, sg):.2f}, speed cv predicted {sp.std() / sp.mean():.2f} / true "
            f"{sg.std() / sg.mean():.2f} (true mean {sg.mean():.2f} m per frame), lever L of t_x = L * yaw: predicted {factor(yp, tp[:, 0]):.2f} m, "
            f"true {factor(yg, tg[:, 0]):.2f} m"
        )


if __name__ == "__main__":
    main(sys.argv)
