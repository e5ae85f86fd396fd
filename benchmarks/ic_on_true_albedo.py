"""What IID-LI's intensity consistency asks of the albedo: the term scored on the TRUE albedo.

IID-LI's ``ic`` term (:func:`liet.losses.functional.intensity_consistency_loss`) is a masked
L1 between the gray albedo and the LiDAR intensity on the observed points. An albedo that the
term pushes towards should score ~0 when it is the truth. This script scores the dataset's
ground-truth albedo files (gamma-encoded, as the networks output and the albedo domain
stores them) for each ``albedo_gamma`` (``loss.lidar_gamma``: 1 compares the stored values,
2.2 decodes them to linear light first), absolute and instance-normalised
(``loss.ic_normalize``)::

    python benchmarks/ic_on_true_albedo.py ~/.cache/liet/synthetic-v2-ideal --gammas 1,2.2

With the embedded ``ideal`` sensor (the gray linear albedo at the points) a term whose best
value is not the true albedo's pulls the model away from it; with ``reflectivity`` or
``intensity`` the figures say how far the sensor itself is from the albedo. Also reported: the
true albedo at half its brightness, to show which way an absolute term pulls.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

if __name__ == "__main__" and Path(sys.path[0] or os.curdir).resolve() == Path(__file__).resolve().parent:
    sys.path[0] = str(Path(__file__).resolve().parents[1])  # this checkout's liet

import numpy as np  # noqa: E402
import torch  # noqa: E402

from liet.data import PairedDataset  # noqa: E402
from liet.losses.functional import intensity_consistency_loss  # noqa: E402


def ic_on_true_albedo(root: str | os.PathLike, gammas: tuple[float, ...] = (1.0, 2.2),
                      split: str = "test", scale: float = 1.0) -> dict[tuple[float, bool], float]:
    """The mean over the split's images of the ``ic`` term on ``scale`` x the true albedo.

    Args:
        root: a dataset with ground-truth albedo (``albedo/``) and LiDAR.
        gammas: ``albedo_gamma`` values, each > 0.
        split: the split to read.
        scale: the albedo files' values are multiplied by this (in (0, 1]) before scoring.

    Returns:
        ``{(gamma, normalize): mean ic}`` for ``normalize`` False and True; values >= 0
        (absolute: in [0, 1]); images without LiDAR points are skipped.

    Raises:
        ValueError: a gamma <= 0, a scale outside (0, 1], or an item without ``albedo/``
            (the message names the item).
    """
    if any(not g > 0 for g in gammas):
        raise ValueError(f"gammas must be > 0, got {gammas}")
    if not 0 < scale <= 1:
        raise ValueError(f"scale must be in (0, 1], got {scale}")
    ds = PairedDataset(root, split, ground_truth=True)
    values: dict[tuple[float, bool], list[float]] = {(g, n): [] for g in gammas for n in (False, True)}
    for i in range(len(ds)):
        item = ds[i]
        if "albedo" not in item:
            raise ValueError(f"{root}: item {item['name']!r} has no ground-truth albedo (albedo/)")
        if item["mask"].sum() == 0:
            continue
        albedo, lidar, mask = item["albedo"][None] * scale, item["lidar"][None], item["mask"][None]
        for g, n in values:
            values[g, n].append(float(intensity_consistency_loss(albedo, lidar, mask, n,
                                                                 albedo_gamma=g)))
    return {k: float(np.mean(v)) if v else float("nan") for k, v in values.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", type=Path, help="dataset folder (image/, lidar/, albedo/, splits/)")
    ap.add_argument("--gammas", default="1,2.2", help="comma-separated albedo_gamma values")
    ap.add_argument("--split", default="test")
    a = ap.parse_args(argv)
    gammas = tuple(float(g) for g in a.gammas.split(",") if g.strip())
    true = ic_on_true_albedo(a.root, gammas, a.split)
    half = ic_on_true_albedo(a.root, gammas, a.split, scale=0.5)
    print(f"ic on the true albedo of {a.root} ({a.split}); lower = the term agrees with the truth")
    print("| albedo_gamma | ic | ic, albedo x 0.5 | ic_normalize | ic_normalize, albedo x 0.5 |")
    print("|---|---|---|---|---|")
    for g in gammas:
        print(f"| {g:g} | {true[g, False]:.4f} | {half[g, False]:.4f} | {true[g, True]:.4f} "
              f"| {half[g, True]:.4f} |")
    return 0


if __name__ == "__main__":
    torch.set_num_threads(1)
    sys.exit(main())
