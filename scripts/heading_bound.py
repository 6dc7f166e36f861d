"""How much of the 5-frame snippet ATE a wrong direction of travel alone costs.

Usage: .venv/bin/python scripts/heading_bound.py DATA [SEQ ...]   (default 09 10; DATA as `repro synth`
or KITTI odometry lays it out: DATA/poses/SEQ.txt)

Every pose below is the ground truth except the heading of each frame-to-frame translation, the angle
h = atan2(t_x, t_z) of t in the camera's x-z plane; its length, its t_y and the rotation stay exact:

- "heading = k yaw": h = k * yaw (yaw = atan2(R_02, R_22) of that frame's rotation), with k fitted to the
  sequence (least squares of h on yaw), and with fixed k = 2.3 and 0: a pose net that takes its heading
  from its rotation, as the project's nets do (docs/RESULTS.md sections D-K), at its best;
- "heading noise s": h = h_true + N(0, s^2) per frame (seed 0), s in degrees.

The snippets are SfMLearner's 5-frame snippets at every start frame, scored as `fogvo-metrics` does:
positions relative to the first frame, one least-squares scale per snippet, RMSE over the 5 positions,
mean over the snippets. Prints one line per sequence and case.
"""
import sys

import numpy as np


def load_poses(path):
    r = np.loadtxt(path).reshape(-1, 3, 4)
    p = np.tile(np.eye(4), (len(r), 1, 1))
    p[:, :3, :] = r
    return p


def snippet_ate(gt, pred):
    gt = gt - gt[0]
    pred = pred - pred[0]
    scale = np.sum(gt * pred) / max(np.sum(pred ** 2), 1e-12)
    return float(np.sqrt(np.mean(np.sum((scale * pred - gt) ** 2, axis=1))))


def with_heading(t_rel, heading):
    t = t_rel.copy()
    m = np.hypot(t[0, 3], t[2, 3])
    t[0, 3], t[2, 3] = m * np.sin(heading), m * np.cos(heading)
    return t


def mean_ate(rel, headings):
    errs = []
    for i in range(len(rel) - 3):
        tg, tp = np.eye(4), np.eye(4)
        pg, pp = [np.zeros(3)], [np.zeros(3)]
        for j in range(i, i + 4):
            tg = tg @ rel[j]
            tp = tp @ with_heading(rel[j], headings[j])
            pg.append(tg[:3, 3])
            pp.append(tp[:3, 3])
        errs.append(snippet_ate(np.array(pg), np.array(pp)))
    return float(np.mean(errs))


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    root, seqs = sys.argv[1], sys.argv[2:] or ['09', '10']
    for seq in seqs:
        p = load_poses(f'{root}/poses/{seq}.txt')
        rel = [np.linalg.inv(p[i]) @ p[i + 1] for i in range(len(p) - 1)]
        yaw = np.array([np.arctan2(t[0, 2], t[2, 2]) for t in rel])
        head = np.array([np.arctan2(t[0, 3], t[2, 3]) for t in rel])
        k_fit = float(np.sum(head * yaw) / np.sum(yaw ** 2))
        print(f'{seq}: {len(rel) - 3} snippets')
        for name, k in ((f'heading = {k_fit:.2f} yaw (fitted)', k_fit), ('heading = 2.3 yaw', 2.3), ('heading = 0', 0.0)):
            print(f'  {name}: ATE-5 {mean_ate(rel, k * yaw):.4f} m')
        rng = np.random.default_rng(0)
        for s in (0.25, 0.5, 1.0, 1.5, 2.0):
            noisy = head + np.radians(s) * rng.standard_normal(len(head))
            print(f'  heading noise {s} deg: ATE-5 {mean_ate(rel, noisy):.4f} m')


if __name__ == '__main__':
    main()
