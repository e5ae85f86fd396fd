"""How bright are LIET's two albedos, x_RI and x_RL, against the true albedo, in light and in shadow?

L_AA (LIET paper, eq. 8) compares the image path's albedo x_RI with the LiDAR path's x_RL
after instance norm, which removes each map's mean and scale: with it, nothing in L_AA sets
how bright either albedo is, and without it (Table 4's "w/o In") L_AA ties their absolute
levels. This script measures those levels on a test split with ground truth, per image at
the observed LiDAR points, as the median of gray(albedo) / gray(true albedo), both as stored
(gamma-encoded), over the points in light and over those in a cast shadow; then the mean over
images. 1 is the true brightness; a path that is darker in shadow than in light keeps the
shadow in its albedo. A model without a LiDAR path is measured on its albedo only::

    python benchmarks/albedo_levels.py ~/.cache/liet/synthetic-v2-ideal \\
        runs/study/runs/liet_anchored_no_in/ideal/seed1/checkpoints/model.safetensors \\
        runs/study/runs/liet_anchored_no_gray/ideal/seed1/checkpoints/model.safetensors
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Mapping
from pathlib import Path

if __name__ == "__main__" and Path(sys.path[0] or os.curdir).resolve() == Path(__file__).resolve().parent:
    sys.path[0] = str(Path(__file__).resolve().parents[1])  # this checkout's liet

import numpy as np  # noqa: E402
import torch  # noqa: E402
from kornia.color import rgb_to_grayscale  # noqa: E402

from liet.data import PairedDataset  # noqa: E402

#: Fewer observed points than this in a region (light or shadow) and an image's ratio there
#: is not computed.
MIN_POINTS = 10
REGIONS = ("lit", "shadow")


def albedo_levels(root: str | os.PathLike,
                  albedos_of: Callable[[dict], Mapping[str, torch.Tensor]],
                  split: str = "test", every: int = 1) -> dict[str, dict[str, float]]:
    """The brightness of each albedo ``albedos_of`` gives, relative to the true albedo.

    Args:
        root: a paired dataset with ground truth (``image/``, ``lidar/``, ``mask/``,
            ``albedo/``, ``shadow/``).
        albedos_of: maps one item (``image`` (3, H, W), ``lidar`` and ``mask`` (1, H, W), all
            in [0, 1]) to named albedos, each (1, 3, H, W) or (3, H, W) in [0, 1],
            gamma-encoded like the images (e.g. ``{"x_RI": ..., "x_RL": ...}``).
        split: the split to read.
        every: measure every ``every``-th item (1: all).

    Returns:
        name -> ``{"lit": r, "shadow": r, "images": n}``: ``r`` the mean over images of the
        median gray(albedo) / gray(true albedo) at the observed points outside / inside the
        cast shadows (NaN where no image has ``MIN_POINTS`` such points), ``n`` the images
        with at least one region measured.

    Raises:
        ValueError: ``every`` < 1, an item without ground-truth ``albedo`` or ``shadow``, an
            albedo of the wrong size (the message names the item and the albedo), or no item
            with ``MIN_POINTS`` observed points in either region.
    """
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    data = PairedDataset(root, split, ground_truth=True)
    ratios: dict[str, dict[str, list[float]]] = {}
    counted: dict[str, int] = {}
    for i in range(0, len(data), every):
        item = data[i]
        for key in ("albedo", "shadow"):
            if key not in item:
                raise ValueError(f"{root}: item {item['name']!r} has no ground-truth {key} ({key}/)")
        height, width = item["image"].shape[-2:]
        truth = rgb_to_grayscale(item["albedo"][None].float())[0, 0]
        observed = (item["mask"][0] > 0) & (truth > 1e-3)
        shadow = item["shadow"][0] > 0
        regions = {"lit": observed & ~shadow, "shadow": observed & shadow}
        regions = {k: v for k, v in regions.items() if int(v.sum()) >= MIN_POINTS}
        if not regions:
            continue
        with torch.inference_mode():
            albedos = albedos_of(item)
        for name, albedo in albedos.items():
            if albedo.numel() != 3 * height * width:
                raise ValueError(f"item {item['name']!r}: albedo {name!r} has shape "
                                 f"{tuple(albedo.shape)}, expected (3, {height}, {width})")
            gray = rgb_to_grayscale(albedo.reshape(1, 3, height, width).float())[0, 0]
            per = ratios.setdefault(name, {r: [] for r in REGIONS})
            for region, points in regions.items():
                per[region].append(float((gray[points] / truth[points]).median()))
            counted[name] = counted.get(name, 0) + 1
    if not counted:
        raise ValueError(f"{root}: no {split} item with >= {MIN_POINTS} observed points "
                         "in light or in shadow")
    return {name: {**{r: float(np.mean(v)) if v else float("nan") for r, v in per.items()},
                   "images": counted[name]} for name, per in ratios.items()}


def model_albedos(model: torch.nn.Module) -> Callable[[dict], dict[str, torch.Tensor]]:
    """``albedos_of`` for :func:`albedo_levels` of a trained model: its albedo at inference
    (``x_RI`` for LIET) and, for a model with a LiDAR-encoder path, that path's ``x_RL``."""
    from liet.eval.lidar_path import LidarPathAlbedo, has_lidar_path

    lidar_path = LidarPathAlbedo(model) if has_lidar_path(model) else None

    def albedos_of(item: dict) -> dict[str, torch.Tensor]:
        inputs = (item["image"][None], item["lidar"][None], item["mask"][None])
        out = {"x_RI": model.decompose(*inputs)[0]}
        if lidar_path is not None:
            out["x_RL"] = lidar_path.decompose(*inputs)[0]
        return out

    return albedos_of


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", type=Path, help="dataset with ground-truth albedo/ and shadow/")
    ap.add_argument("checkpoints", type=Path, nargs="+", help="model.safetensors files")
    ap.add_argument("--split", default="test")
    ap.add_argument("--every", type=int, default=1, help="measure every N-th item")
    a = ap.parse_args(argv)
    import liet

    print(f"gray(albedo) / gray(true albedo) at the observed points of {a.root} ({a.split}, "
          f"every {a.every}), median per image, mean over images")
    print("| checkpoint | x_RI lit | x_RI shadow | x_RL lit | x_RL shadow | images |")
    print("|---|---|---|---|---|---|")
    for path in a.checkpoints:
        model = liet.load_model(path).eval()
        levels = albedo_levels(a.root, model_albedos(model), a.split, a.every)
        cells = [f"{levels[n][r]:.2f}" if n in levels else "–" for n in ("x_RI", "x_RL")
                 for r in REGIONS]
        print(f"| {path} | {' | '.join(cells)} | {levels['x_RI']['images']} |")
    return 0


if __name__ == "__main__":
    torch.set_num_threads(1)
    sys.exit(main())
