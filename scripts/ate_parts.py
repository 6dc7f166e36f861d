"""Which part of the predicted motion the 5-frame snippet ATE comes from.

Usage: .venv/bin/python scripts/ate_parts.py RUN/eval/pose [...]
(folders as for scripts/pose_errors.py).

For each sequence it prints SfMLearner's snippet ATE (positions relative to the snippet's first frame,
one least-squares scale s = <gt, pred> / <pred, pred>, error sqrt(sum |s pred - gt|^2) / N) of the
predicted pairs, and of hybrids in which one part of every predicted pair is replaced by the truth's:
- lengths: each translation rescaled to the true length (what speed errors cost);
- rotations: the true rotation, the predicted translation;
- directions: the predicted length along the true direction (heading and vertical together);
- heading: the true x-z direction with the predicted |t_xz| and t_y;
- vertical: the predicted x-z direction, t_y set to the true angle above the x-z plane;
- vertical = C: every translation's vertical angle set to one constant C, the predictions' own mean
  over the sequence (uses no ground truth) and the truth's mean (an oracle for the camera's pitch).
The last row, the truth with each snippet's mean length on every pair, is the floor of a predictor
that knows every direction and no speed change.
"""
import sys

import numpy as np

from pose_errors import snippets, vertical


def chain(ps):
    T = np.eye(4)
    xs = [T[:3, 3].copy()]
    for p in ps:
        T = T @ p
        xs.append(T[:3, 3].copy())
    return np.array(xs)


def ate(gt_pairs, pred_pairs):
    gt, pr = chain(gt_pairs), chain(pred_pairs)
    gt, pr = gt - gt[0], pr - pr[0]
    s = np.sum(gt * pr) / max(np.sum(pr ** 2), 1e-12)
    return np.sqrt(np.sum((s * pr - gt) ** 2)) / len(gt)


def with_t(p, t):
    q = p.copy()
    q[:3, 3] = t
    return q


def unit(t):
    return t / max(np.linalg.norm(t), 1e-12)


def at_vertical(t, deg):
    """t turned in its vertical plane to the angle deg above the x-z plane, same length and heading."""
    h, n, a = np.hypot(t[0], t[2]), np.linalg.norm(t), np.radians(deg)
    return np.array([t[0] / h * np.cos(a) * n, np.sin(a) * n, t[2] / h * np.cos(a) * n])


def at_heading(t, truth):
    """t with the x-z direction of truth, its own |t_xz| and t_y."""
    k = np.hypot(t[0], t[2]) / np.hypot(truth[0], truth[2])
    return np.array([truth[0] * k, t[1], truth[2] * k])


HYBRIDS = {
    'lengths': lambda p, g: with_t(p, unit(p[:3, 3]) * np.linalg.norm(g[:3, 3])),
    'rotations': lambda p, g: with_t(g, p[:3, 3]),
    'directions': lambda p, g: with_t(p, unit(g[:3, 3]) * np.linalg.norm(p[:3, 3])),
    'heading': lambda p, g: with_t(p, at_heading(p[:3, 3], g[:3, 3])),
    'vertical': lambda p, g: with_t(p, at_vertical(p[:3, 3], vertical(g[:3, 3]))),
}


def main(folders):
    for d in folders:
        print(d)
        for seq, P, G in snippets(d):
            mean = lambda f: np.mean([ate(gs, [f(p, g) for p, g in zip(ps, gs)]) for ps, gs in zip(P, G)])
            row = [f"net {mean(lambda p, g: p):.4f}"]
            row += [f"true {k} {mean(f):.4f}" for k, f in HYBRIDS.items()]
            own = np.mean([vertical(p[:3, 3]) for ps in P for p in ps])
            tru = np.mean([vertical(g[:3, 3]) for gs in G for g in gs])
            for name, c in (('own mean', own), ('true mean', tru)):
                row.append(f"vertical = {name} ({c:+.2f}°) {mean(lambda p, g: with_t(p, at_vertical(p[:3, 3], c))):.4f}")
            floor = np.mean([ate(gs, [with_t(g, unit(g[:3, 3]) * np.mean([np.linalg.norm(x[:3, 3]) for x in gs]))
                                      for g in gs]) for gs in G])
            row.append(f"truth at constant speed {floor:.4f}")
            print(f"  {seq}: " + '; '.join(row))


if __name__ == '__main__':
    main(sys.argv[1:])
