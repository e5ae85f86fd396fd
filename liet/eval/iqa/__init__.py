"""No-reference image-quality figures for decompositions (LIET Table 2 style).

Built in and offline: :func:`piqe` (Venkatanath et al. 2015; 0-100, lower = better).
Learned metrics (MANIQA, TReS, MUSIQ, HyperIQA, DBCNN) and BRISQUE / NIQE only through
:func:`iqa_backend` / :func:`register_backend` with weights the user supplies locally.

Example:
    >>> import torch
    >>> from liet.eval.iqa import score
    >>> figures = score(torch.rand(2, 3, 32, 32), metrics=("piqe",), reduction="none")
    >>> len(figures["piqe"]), all(0 <= v <= 100 for v in figures["piqe"])
    (2, True)
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from liet.data.io import read_image

from .backends import (
    EXTERNAL_METRICS,
    Backend,
    IQABackendError,
    available_metrics,
    iqa_backend,
    register_backend,
)
from .piqe import piqe, piqe_maps

__all__ = [
    "EXTERNAL_METRICS",
    "Backend",
    "IQABackendError",
    "available_metrics",
    "iqa_backend",
    "piqe",
    "piqe_maps",
    "register_backend",
    "score",
]

ImageLike = Tensor | np.ndarray | str | os.PathLike


def _as_chw(image: Tensor | np.ndarray) -> Tensor:
    """(3, H, W) float32 [0, 1] on the CPU from the accepted layouts and dtypes."""
    if isinstance(image, Tensor):
        x = image.detach().cpu()
        x = x.float() / 255.0 if x.dtype == torch.uint8 else x.float()
    else:
        a = np.asarray(image)
        scale = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}.get(a.dtype, 1.0)
        x = torch.from_numpy(np.asarray(a, dtype=np.float32) / np.float32(scale))
    if x.ndim == 2:
        x = x[None]
    if x.ndim == 3 and x.shape[0] not in (1, 3) and x.shape[-1] in (1, 3):
        x = x.permute(2, 0, 1)
    if x.ndim != 3 or x.shape[0] not in (1, 3):
        raise ValueError(f"an image must be (3, H, W), (H, W, 3) or (H, W), got {tuple(x.shape)}")
    return x.expand(3, -1, -1).contiguous()


def _iter_images(images: ImageLike | Sequence[ImageLike]) -> Iterable[Tensor]:
    if isinstance(images, (str, os.PathLike)):
        images = [images]
    elif isinstance(images, (Tensor, np.ndarray)):
        if images.ndim == 4:
            images = list(images)
        else:
            images = [images]
    for item in images:
        if isinstance(item, (str, os.PathLike)):
            yield torch.from_numpy(read_image(Path(item))).permute(2, 0, 1)
        else:
            yield _as_chw(item)


def score(
    images: ImageLike | Sequence[ImageLike],
    metrics: Sequence[str] = ("piqe",),
    reduction: str = "mean",
) -> dict[str, float | list[float]]:
    """Image-quality figures of one or more images.

    Args:
        images: a (B, 3, H, W) batch, one (3, H, W) / (H, W, 3) / (H, W) image, an image
            file, or a sequence of those; tensors or arrays, floats in [0, 1] (uint8 / uint16
            are scaled). Gray images are repeated to RGB for the metrics.
        metrics: metric names (see :func:`available_metrics`; learned ones need
            :func:`iqa_backend` with local weights first).
        reduction: ``"mean"`` (one float per metric) or ``"none"`` (a list, one per image).

    Returns:
        ``{metric: value}``; NaN means for an empty input.

    Raises:
        IQABackendError: a metric that is unknown or needs weights nobody supplied (raised
            before any image is scored).
        ValueError: a bad reduction or image.
    """
    if reduction not in ("mean", "none"):
        raise ValueError(f"reduction must be 'mean' or 'none', got {reduction!r}")
    if isinstance(metrics, str):
        metrics = (metrics,)
    backends = [iqa_backend(m) for m in metrics]
    values: dict[str, list[float]] = {b.name: [] for b in backends}
    for image in _iter_images(images):
        for b in backends:
            values[b.name].append(b(image))
    if reduction == "none":
        return dict(values)
    return {k: float(np.mean(v)) if v else float("nan") for k, v in values.items()}
