"""Diagnostics of LIET's LiDAR path: does the albedo it aligns the image path to make sense?

LIET's albedo-alignment loss (LIET paper, eq. 8) pulls the image path's albedo ``x_RI``
towards the LiDAR path's ``x_RL = G_R(c_L, f_L(p_L)_R)``. That only helps if ``x_RL``
follows the intensity it came from and if the intensity orders the albedos the way the
visible albedo does. These figures say which, on a paired dataset with judgments:

===============================  ==========================================================
``lidar_path/rank_corr``         Spearman rank correlation between gray ``x_RL`` (BT.601, as
                                 in L_AA) and the
                                 intensity on the observed points, mean over images
                                 (1: follows it; < 0: an *inverted* LiDAR path)
``lidar_path/rank_corr_min``     the lowest per-image correlation
``lidar_path/inverted_share``    share of images whose correlation is negative
``lidar_path/aa``                L_AA between ``x_RI`` and ``x_RL`` on the split (its trend
                                 over training says whether the image path converges)
``lidar_path/<figure>``          every figure of :func:`liet.eval.evaluate_model` for
                                 ``x_RL`` used as the albedo (WHDR, shadow-edge WHDR,
                                 leakage, ...)
``lidar_fill/<figure>``          the same for the intensity itself, each pixel filled from
                                 its nearest return (gray albedo): what the sensor says
===============================  ==========================================================

:func:`lidar_path_warnings` turns them into one-line warnings (an inverted or uninformative
LiDAR path, a LiDAR that orders the judged pairs worse than chance, an L_AA that does not
fall). The trainer logs the figures at every evaluation of a model with a LiDAR path and
prints the warnings; ``liet eval`` reports them for such checkpoints.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import kornia
import numpy as np
import torch
from scipy.stats import spearmanr
from torch import Tensor, nn

from liet.data.paired import PairedDataset
from liet.eval.evaluate import evaluate_model
from liet.losses import AlbedoAlignmentLoss
from liet.models.base import DecompositionModel
from liet.models.densifier import nearest_return_fill

__all__ = [
    "LidarFillAlbedo",
    "LidarPathAlbedo",
    "has_lidar_path",
    "lidar_fill_figures",
    "lidar_path_diagnostics",
    "lidar_path_warnings",
    "rank_correlation",
]

#: Below this mean rank correlation the LiDAR path counts as inverted.
INVERTED_BELOW = -0.1
#: Below this (absolute) mean rank correlation it counts as uninformative.
UNINFORMATIVE_BELOW = 0.3
#: A balanced WHDR above this orders the judged pairs worse than chance.
CHANCE_WHDR = 0.5


def has_lidar_path(model: nn.Module) -> bool:
    """Whether ``model`` has a separate LiDAR-encoder path (an ``L`` domain with a style
    mapping), as LIET does; IID-LI feeds the LiDAR to its image encoders instead."""
    domains = getattr(model, "domains", None)
    arch = getattr(model, "arch", None)
    return (domains is not None and "L" in domains and arch is not None
            and "L" in getattr(arch, "mappings", {}))


class LidarPathAlbedo(DecompositionModel):
    """A trained LIET's LiDAR-encoder path as a decomposition model: ``(x_RL, x_SL)``.

    ``decompose(image, lidar, mask)`` ignores the image and returns
    ``G_R(c_L, f_L(p_L)_R)`` and ``G_S(c_L, f_L(p_L)_S)`` of the LiDAR map, in [0, 1].
    """

    needs_lidar = True

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        if not has_lidar_path(model):
            raise ValueError(f"{type(model).__name__} has no LiDAR-encoder path (domain 'L')")
        self.model = model
        self.size_multiple = model.size_multiple

    def _decompose(self, image: Tensor, lidar: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
        m = self.model
        content, style = m.encode("L", m.to_network(lidar))
        codes = m.map_style("L", style)
        return (m.from_network(m.decode("R", content, codes["R"])),
                m.from_network(m.decode("S", content, codes["S"])))


class LidarFillAlbedo(DecompositionModel):
    """The LiDAR intensity as an albedo: gray, filled from the nearest return; shade =
    image / albedo (clipped to [0, 1]). How well the sensor alone orders judged pairs."""

    needs_lidar = True

    def _decompose(self, image: Tensor, lidar: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
        filled = [nearest_return_fill(lid, m > 0)
                  for lid, m in zip(lidar[:, 0].float().cpu().numpy(),
                                    mask[:, 0].float().cpu().numpy())]
        albedo = torch.from_numpy(np.stack(filled)).to(image)[:, None].expand(-1, 3, -1, -1)
        return albedo.contiguous(), (image / albedo).clamp(0, 1)


def rank_correlation(a: Tensor, b: Tensor, mask: Tensor) -> float:
    """Spearman rank correlation of two maps on the masked pixels (NaN with < 3 points or
    a constant map).

    Args:
        a, b: ``(H, W)`` or ``(1, H, W)`` maps.
        mask: same spatial size, nonzero = use the pixel.
    """
    m = mask.reshape(-1) > 0
    x = a.reshape(-1)[m].double().cpu().numpy()
    y = b.reshape(-1)[m].double().cpu().numpy()
    if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    return float(spearmanr(x, y).statistic)


def _items(root: Path, split: str | None):
    data = PairedDataset(root, split, ground_truth=False)
    for i in range(len(data)):
        yield data[i]


@functools.lru_cache(maxsize=8)
def _fill_figures_cached(root: str, split: str | None, stamp: float) -> tuple[tuple[str, Any], ...]:
    r = evaluate_model(LidarFillAlbedo(), root, split)
    return tuple(r.items())


def lidar_fill_figures(root: str | os.PathLike, split: str | None = "test") -> dict[str, Any]:
    """:func:`~liet.eval.evaluate_model`'s figures of :class:`LidarFillAlbedo` on a dataset
    (cached per dataset folder and split while the folder's lidar/ is unchanged)."""
    root = Path(root)
    stamp = (root / "lidar").stat().st_mtime if (root / "lidar").exists() else 0.0
    return dict(_fill_figures_cached(str(root.resolve()), split, stamp))


@torch.no_grad()
def lidar_path_diagnostics(
    model: nn.Module,
    root: str | os.PathLike,
    split: str | None = "test",
    *,
    device: str | torch.device = "cpu",
    aa_loss: nn.Module | None = None,
    fill: bool = True,
    **eval_options: Any,
) -> dict[str, Any]:
    """The LiDAR-path figures of the module docstring for ``model`` on ``root``'s ``split``.

    Args:
        model: a model with a LiDAR path (:func:`has_lidar_path`), e.g. ``liet``.
        root: paired dataset folder (image, lidar, mask; judgments and ground truth for the
            WHDR and leakage figures).
        split: split name, or ``None`` for every image.
        device: where the model runs.
        aa_loss: the L_AA module to measure ``lidar_path/aa`` with (default: eq. 8 with the
            statistics over the observed points, :class:`~liet.losses.AlbedoAlignmentLoss`
            with ``masked_statistics=True``).
        fill: also score the intensity itself (``lidar_fill/*``).
        **eval_options: passed to :func:`~liet.eval.evaluate_model` for the ``lidar_path/``
            and ``lidar_fill/`` figures (``judgments``, ``encoding``, ``delta``, ...).

    Returns:
        name -> value (floats, plus the counts of the evaluations).
    """
    if not has_lidar_path(model):
        raise ValueError(f"{type(model).__name__} has no LiDAR-encoder path: no diagnostics")
    aa_loss = aa_loss or AlbedoAlignmentLoss(masked_statistics=True)
    root = Path(root)
    was_training = model.training
    model.eval()
    corr, aa = [], []
    try:
        for item in _items(root, split):
            image = item["image"][None].to(device)
            lidar = item["lidar"][None].to(device)
            mask = item["mask"][None].to(device)
            c_l, p_l = model.encode("L", model.to_network(lidar))
            x_rl = model.from_network(model.decode("R", c_l, model.map_style("L", p_l)["R"]))
            c_i, p_i = model.encode("I", model.prepare_image(image))
            x_ri = model.from_network(model.decode("R", c_i, model.map_style("I", p_i)["R"]))
            x_rl, x_ri = x_rl.float(), x_ri.float()
            gray = kornia.color.rgb_to_grayscale(x_rl)[:, 0] if x_rl.shape[1] == 3 else x_rl[:, 0]
            corr.append(rank_correlation(gray[0], lidar[0, 0], mask[0, 0]))
            if mask.any():
                aa.append(float(aa_loss(x_ri, x_rl, mask)))
    finally:
        model.train(was_training)
    valid = [c for c in corr if not math.isnan(c)]
    out: dict[str, Any] = {
        "lidar_path/rank_corr": float(np.mean(valid)) if valid else float("nan"),
        "lidar_path/rank_corr_min": float(np.min(valid)) if valid else float("nan"),
        "lidar_path/inverted_share": float(np.mean([c < 0 for c in valid])) if valid else float("nan"),
        "lidar_path/aa": float(np.mean(aa)) if aa else float("nan"),
    }
    path = evaluate_model(LidarPathAlbedo(model), root, split, device=device, **eval_options)
    out.update({f"lidar_path/{k}": v for k, v in path.items()})
    if fill:
        figures = (evaluate_model(LidarFillAlbedo(), root, split, **eval_options) if eval_options
                   else lidar_fill_figures(root, split))
        out.update({f"lidar_fill/{k}": v for k, v in figures.items()})
    return out


def _balanced_whdr(figures: Mapping[str, Any], prefix: str) -> float | None:
    for key in (f"{prefix}balanced/whdr", f"{prefix}whdr"):
        v = figures.get(key)
        if isinstance(v, (int, float)) and not math.isnan(v):
            return float(v)
    return None


def lidar_path_warnings(
    figures: Mapping[str, Any], history: Sequence[tuple[int, float]] = ()
) -> list[str]:
    """One-line warnings for :func:`lidar_path_diagnostics`' figures (empty when all is well).

    Args:
        figures: the diagnostics of one evaluation.
        history: ``(step, lidar_path/aa)`` of the earlier evaluations of the same run, oldest
            first; with two or more values an L_AA that has not fallen is reported.
    """
    out = []
    r = figures.get("lidar_path/rank_corr")
    if isinstance(r, float) and not math.isnan(r):
        if r < INVERTED_BELOW:
            out.append(
                f"inverted LiDAR path: gray x_RL ranks against the LiDAR intensity "
                f"(lidar_path/rank_corr {r:+.2f}); L_AA copies the inversion into the albedo "
                "(anchor the path: loss.anchor)")
        elif abs(r) < UNINFORMATIVE_BELOW:
            out.append(f"uninformative LiDAR path: gray x_RL hardly follows the intensity "
                       f"(lidar_path/rank_corr {r:+.2f})")
    w = _balanced_whdr(figures, "lidar_path/")
    if w is not None and w > CHANCE_WHDR:
        out.append(f"the LiDAR-path albedo x_RL orders the judged pairs worse than chance "
                   f"(lidar_path balanced WHDR {w:.3f})")
    w = _balanced_whdr(figures, "lidar_fill/")
    if w is not None and w > CHANCE_WHDR:
        out.append(f"the LiDAR intensity itself orders the judged pairs worse than chance "
                   f"(lidar_fill balanced WHDR {w:.3f}): its material contrasts disagree with "
                   "the visible albedo, so aligning to it costs WHDR")
    aa = figures.get("lidar_path/aa")
    if len(history) >= 2 and isinstance(aa, float) and not math.isnan(aa):
        first_step, first = history[0]
        if aa >= first:
            out.append(f"L_AA has not fallen on the test split: {first:.4f} at step "
                       f"{first_step}, {aa:.4f} now (lidar_path/aa): the image path is not "
                       "converging onto the LiDAR path's albedo")
    return out
