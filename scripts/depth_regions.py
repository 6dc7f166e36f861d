"""Depth error of a run by image region and by true depth.

Usage: .venv/bin/python scripts/depth_regions.py DATA RUN [RUN ...]
(DATA a `repro synth` world with its depth PNGs; RUN a variant's folder whose eval/depth/SEQ/*.png
`repro eval depth` wrote, e.g. runs/x/baseline).

Every 7th frame of 09 and 10: the prediction is median-scaled to the ground truth over the valid pixels
(depth in (0, 50] m, as the depth evaluation does), clipped to [1e-3, 50], and the mean absolute
relative error |d - d*| / d* is printed over the top, middle and bottom third of the rows (with each
third's share of the valid pixels) and over true depths below 8 m, 8-20 m and 20-50 m (with the pixel
counts in thousands).
"""
import sys

import numpy as np
from PIL import Image


def load(path):
    return np.array(Image.open(path)).astype(np.float64) / 256.0


def main(data, runs):
    for run in runs:
        rows, bins = {}, {}
        for seq, n in (("09", 1591), ("10", 1201)):
            for i in range(0, n, 7):
                g = load(f"{data}/sequences/{seq}/depth/{i:06d}.png")
                p = load(f"{run}/eval/depth/{seq}/{i:06d}.png")
                valid = (g > 1e-3) & (g <= 50)
                q = np.clip(p * np.median(g[valid]) / np.median(p[valid]), 1e-3, 50)
                err = np.abs(q - g) / np.maximum(g, 1e-3)
                h = g.shape[0]
                for name, (a, b) in {"top": (0, h // 3), "mid": (h // 3, 2 * h // 3), "bot": (2 * h // 3, h)}.items():
                    m = valid.copy()
                    m[:a] = False
                    m[b:] = False
                    rows.setdefault(name, []).append(err[m])
                for name, (a, b) in {"<8": (0, 8), "8-20": (8, 20), "20-50": (20, 50.1)}.items():
                    bins.setdefault(name, []).append(err[valid & (g >= a) & (g < b)])
        total = sum(np.concatenate(v).size for v in rows.values())
        by_row = " ".join(f"{k} {np.concatenate(v).mean():.3f} ({100 * np.concatenate(v).size / total:.0f}%)" for k, v in rows.items())
        by_depth = " ".join(f"{k} m {np.concatenate(v).mean():.3f} ({np.concatenate(v).size // 1000}k)" for k, v in bins.items())
        print(f"{run}: rows {by_row} | depth {by_depth}")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2:])
