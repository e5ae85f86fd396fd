"""Diagnostics of IID-LI's densification module: does it fill the LiDAR map it is given?

IID-LI's main networks read the LiDAR intensity densified by a small U-Net
(:meth:`liet.models.IntrinsicModel.densify`). The module is trained on the task these
figures score: a share of the observed returns is hidden from its input, and it is scored
on them. The same is done here on a split, against the simplest densifier there is, each
hidden return filled from its nearest kept return
(:func:`liet.models.densifier.nearest_return_fill`):

===============================  ==========================================================
``densifier/mae``                mean absolute error of the module on the hidden returns
``densifier/mae_nearest``        the same for nearest-kept-return fill
``densifier/corr``               Pearson correlation of the module's values with the hidden
                                 returns (pooled over the split; 1: follows them)
``densifier/corr_nearest``       the same for nearest-kept-return fill
``densifier/points``             hidden returns scored
===============================  ==========================================================

The figures need no ground truth beyond the LiDAR itself, so they hold for every sensor.
:class:`DensifiedLidarAlbedo` asks the other question, with ground truth: how well does the
densified map itself order the judged pairs when used as the albedo (the LiDAR channel's
worth to the main networks; :class:`liet.eval.lidar_path.LidarFillAlbedo` is the same for
nearest-return fill; ``benchmarks/densified_albedo.py`` reports both).
:func:`densifier_warnings` reports a module whose values run against the hidden returns or
hardly follow them. The trainer logs the figures at every evaluation of a model with a
densifier and prints the warnings; ``liet eval`` reports them for such checkpoints. Their
cost is one pass of the module per image: at the quick preset about 0.4 s per 240 x 320 image on one core (the
U-Net's convolutions at full resolution), some 40 % on top of IID-LI's evaluation.

Example:
    >>> from liet.eval.densifier import densifier_warnings
    >>> densifier_warnings({"densifier/mae": 0.13, "densifier/mae_nearest": 0.02,
    ...                     "densifier/corr": -0.3})[0].split(":")[0]
    'the densification module runs against the LiDAR returns hidden from it (densifier/corr -0.30, MAE 0.130; nearest-return fill 0.020)'
    >>> densifier_warnings({"densifier/corr": 0.85})  # follows them: no warning
    []
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from liet.data.paired import PairedDataset
from liet.eval.lidar_path import INVERTED_BELOW, UNINFORMATIVE_BELOW
from liet.models.base import DecompositionModel
from liet.models.densifier import nearest_return_fill

__all__ = ["DEFAULT_HOLDOUT", "DensifiedLidarAlbedo", "densifier_diagnostics", "densifier_warnings",
           "has_densifier"]

#: Share of each image's observed returns hidden from the module (IID-LI's ``loss.holdout``).
DEFAULT_HOLDOUT = 0.2


def has_densifier(model: nn.Module) -> bool:
    """Whether ``model`` densifies its LiDAR input (IID-LI)."""
    return getattr(model, "densifier", None) is not None and hasattr(model, "densify")


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    if a.size < 2 or a.std() == 0 or b.std() == 0:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


@torch.no_grad()
def densifier_diagnostics(
    model: nn.Module,
    root: str | os.PathLike,
    split: str | None = "test",
    *,
    holdout: float = DEFAULT_HOLDOUT,
    seed: int = 0,
    device: str | torch.device = "cpu",
) -> dict[str, float]:
    """The figures of the module docstring for ``model``'s densifier on ``root``'s ``split``.

    Args:
        model: a model with a densification module (:func:`has_densifier`), e.g. ``iid_li``.
        root: paired dataset folder (``image/``, ``lidar/``, ``mask/``).
        split: split name, or ``None`` for every image.
        holdout: share of each image's observed returns hidden from the module, in (0, 1).
        seed: seeds which returns are hidden (image ``i`` uses ``seed + i``): the same
            returns for every model scored with the same seed.
        device: where the model runs.

    Returns:
        name -> value; NaN figures where no image has two or more observed returns.

    Raises:
        ValueError: a model without densifier, or ``holdout`` outside (0, 1).
    """
    if not has_densifier(model):
        raise ValueError(f"{type(model).__name__} has no densification module: no diagnostics")
    if not 0.0 < holdout < 1.0:
        raise ValueError(f"holdout must be in (0, 1), got {holdout}")
    data = PairedDataset(Path(root), split, ground_truth=False)
    was_training = model.training
    model.eval()
    pred, near, target = [], [], []
    try:
        for i in range(len(data)):
            item = data[i]
            mask = item["mask"][0] > 0.5
            if int(mask.sum()) < 2:
                continue
            g = torch.Generator().manual_seed(seed + i)
            held = mask & (torch.rand(mask.shape, generator=g) < holdout)
            kept = mask & ~held
            if not held.any() or not kept.any():
                continue
            kept_f = kept[None, None].to(torch.float32)
            lidar = item["lidar"][None].to(torch.float32)
            dense = model.densify((lidar * kept_f).to(device), kept_f.to(device),
                                  item["image"][None].to(device))
            values = item["lidar"][0].numpy()
            held_np = held.numpy()
            pred.append(dense[0, 0].float().cpu().numpy()[held_np])
            near.append(nearest_return_fill(values, kept.numpy())[held_np])
            target.append(values[held_np])
    finally:
        model.train(was_training)
    if not target:
        nan = float("nan")
        return {"densifier/mae": nan, "densifier/mae_nearest": nan, "densifier/corr": nan,
                "densifier/corr_nearest": nan, "densifier/points": 0.0}
    p, n, t = (np.concatenate(x).astype(np.float64) for x in (pred, near, target))
    return {
        "densifier/mae": float(np.abs(p - t).mean()),
        "densifier/mae_nearest": float(np.abs(n - t).mean()),
        "densifier/corr": _pearson(p, t),
        "densifier/corr_nearest": _pearson(n, t),
        "densifier/points": float(t.size),
    }


class DensifiedLidarAlbedo(DecompositionModel):
    """A model's densified LiDAR map used as a gray albedo; shade = image / albedo.

    Wraps a model with a densifier (:func:`has_densifier`): albedo ``(B, 3, H, W)`` is
    ``model.densify(lidar, mask, image)`` (floored at 1e-3) repeated on three channels,
    shade the image divided by it, clipped to [0, 1]. Scored with
    :func:`liet.eval.evaluate_model`, it tells how well the map the main networks read orders
    the judged pairs by itself.
    """

    needs_lidar = True

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        if not has_densifier(model):
            raise ValueError(f"{type(model).__name__} has no densification module")
        self.model = model
        self.size_multiple = getattr(model, "size_multiple", 1)  # padded as the model pads

    def _decompose(self, image: torch.Tensor, lidar: torch.Tensor, mask: torch.Tensor):
        albedo = self.model.densify(lidar, mask, image).clamp(1e-3, 1.0).expand(-1, 3, -1, -1)
        return albedo.contiguous(), (image / albedo).clamp(0, 1)


def densifier_warnings(figures: Mapping[str, Any]) -> list[str]:
    """One-line warnings for :func:`densifier_diagnostics`' figures (empty when all is well):
    a module whose values run against the hidden returns (correlation below
    :data:`~liet.eval.lidar_path.INVERTED_BELOW`) or hardly follow them (below
    :data:`~liet.eval.lidar_path.UNINFORMATIVE_BELOW`), the thresholds of LIET's LiDAR path.
    A module that follows them but misses more than nearest-return fill is not warned about:
    on scan-line LiDAR nearest fill is a strong filler (MAE 0.023 on the embedded test split)."""
    corr = figures.get("densifier/corr")
    if not isinstance(corr, float) or not math.isfinite(corr) or corr >= UNINFORMATIVE_BELOW:
        return []
    what = "runs against" if corr < INVERTED_BELOW else "hardly follows"
    mae, mae_nn = figures.get("densifier/mae", float("nan")), figures.get(
        "densifier/mae_nearest", float("nan"))
    return [f"the densification module {what} the LiDAR returns hidden from it (densifier/corr "
            f"{corr:+.2f}, MAE {mae:.3f}; nearest-return fill {mae_nn:.3f}): the main networks "
            "read a LiDAR map poorer than a nearest-return fill (trained jointly, the image "
            "terms can outweigh loss.dense; loss.dense_detach=true trains it by its own term "
            "only)"]
