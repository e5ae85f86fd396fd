"""What x_RL's rank correlation can reach: the true albedo, blurred, scored like x_RL.

LIET's LiDAR-path diagnostic (``lidar_path/rank_corr``, :mod:`liet.eval.lidar_path`) is the
Spearman correlation between gray x_RL and the intensity on the observed LiDAR points. On a
synthetic dataset with the ``ideal`` sensor the intensity *is* the gray linear true albedo
at the points, so a perfect x_RL scores ~1; but an x_RL with the right values and less fine
detail than the albedo's texture scores less. This script scores the gray true albedo
blurred by a Gaussian of ``sigma`` pixels the same way, which tells how much of a
correlation below 1 is lost detail rather than wrong brightness::

    python benchmarks/rank_ceiling.py ~/.cache/liet/synthetic-v2-ideal --sigmas 0,1,2,4

Any sensor mode can be read; with ``reflectivity`` or ``intensity`` the figures are those
of the true albedo against that sensor (how far the sensor itself is from an albedo).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

if __name__ == "__main__" and Path(sys.path[0] or os.curdir).resolve() == Path(__file__).resolve().parent:
    sys.path[0] = str(Path(__file__).resolve().parents[1])  # this checkout's liet

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from liet.data import PairedDataset  # noqa: E402
from liet.eval.lidar_path import rank_correlation  # noqa: E402


def rank_ceiling(root: str | os.PathLike, sigmas: tuple[float, ...] = (0, 1, 2, 4),
                 split: str = "test") -> dict[float, tuple[float, float]]:
    """Per ``sigma`` (pixels; 0: no blur), the mean and the minimum over the split's images of
    the rank correlation between the blurred gray true albedo and the intensity on the points.

    Args:
        root: a dataset with ground-truth albedo (``albedo/``) and LiDAR.
        sigmas: Gaussian blur widths in pixels, each >= 0.
        split: the split to read.

    Returns:
        ``{sigma: (mean, min)}``, correlations in [-1, 1] (NaN where an image has < 3 points).
    """
    if any(s < 0 for s in sigmas):
        raise ValueError(f"sigmas must be >= 0, got {sigmas}")
    ds = PairedDataset(root, split, ground_truth=True)
    values: dict[float, list[float]] = {s: [] for s in sigmas}
    for i in range(len(ds)):
        item = ds[i]
        if "albedo" not in item:
            raise ValueError(f"{root}: item {item['name']!r} has no ground-truth albedo (albedo/)")
        gray = item["albedo"].mean(0).numpy().astype(np.float32)  # (H, W) in [0, 1]
        for s in sigmas:
            blurred = cv2.GaussianBlur(gray, (0, 0), s) if s > 0 else gray
            values[s].append(rank_correlation(torch.from_numpy(blurred)[None, None],
                                              item["lidar"][None], item["mask"][None]))
    return {s: (float(np.nanmean(v)), float(np.nanmin(v))) for s, v in values.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", type=Path, help="dataset folder (image/, lidar/, albedo/, splits/)")
    ap.add_argument("--sigmas", default="0,1,2,4", help="comma-separated blur widths in pixels")
    ap.add_argument("--split", default="test")
    a = ap.parse_args(argv)
    sigmas = tuple(float(s) for s in a.sigmas.split(",") if s.strip())
    print("| true albedo blurred by | rank corr. mean | min |\n|---|---|---|")
    for s, (mean, low) in rank_ceiling(a.root, sigmas, a.split).items():
        print(f"| {s:g} px | {mean:.3f} | {low:.3f} |")
    return 0


if __name__ == "__main__":
    torch.set_num_threads(1)
    sys.exit(main())
