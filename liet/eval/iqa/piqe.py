"""PIQE: the Perception-based Image Quality Evaluator (no reference, no parameters).

Venkatanath N., Praneeth D., Maruthi Chandrasekhar Bh., S. S. Channappayya and
S. S. Medasani, "Blind image quality evaluation using perception based features",
National Conference on Communications (NCC), 2015. Written for liet from the published
algorithm:

1. Gray level ``I`` in 0..255: the channels quantised to 8-bit levels, then the BT.601
   luma of RGB rounded (as MATLAB's ``rgb2gray`` of an 8-bit image).
2. MSCN coefficients ``(I - mu) / (sigma + 1)``, ``mu`` and ``sigma`` the local mean and
   standard deviation under a 7x7 Gaussian window (sigma 7/6, replicated borders).
3. Non-overlapping 16x16 blocks (the image is symmetrically padded to a multiple of 16).
   A block is *spatially active* when the variance ``v`` of its MSCN values exceeds 0.1;
   only active blocks are scored.
4. An active block has a *noticeable artifact* (blockiness, sudden change) when one of its
   four edges holds a segment of 6 contiguous MSCN values whose standard deviation is below
   0.1 (a flat run on the border of a busy block); it scores ``1 - v``.
5. It is *noisy* when ``sqrt(v) > 2 beta``, with the centre-surround measure
   ``beta = |sqrt(v) - r| / max(sqrt(v), r)`` and ``r`` = std of the two centre columns /
   std of the other 14 columns; it scores ``v``. Both criteria may add up.
6. ``PIQE = 100 (sum of block scores + 1) / (number of active blocks + 1)``: 0 = best,
   100 = worst (a flat image, which has no active block, scores 100).

Variances and standard deviations use the unbiased (N - 1) estimator. Deviations from the
paper, all for robustness: each block score is clipped to [0, 1] (``v`` may exceed 1 at
very strong edges); a centre / surround ratio that is not finite counts as 0. The input is
quantised to 8-bit levels first, so float32, float64 and uint8 copies of an 8-bit image
(e.g. a decomposition read from a PNG) score exactly the same.

Example:
    >>> import numpy as np
    >>> from liet.eval.iqa import piqe
    >>> piqe(np.full((32, 32), 0.5))  # nothing is spatially active
    100.0
"""

from __future__ import annotations

import cv2
import numpy as np
import torch
from numpy.lib.stride_tricks import sliding_window_view

__all__ = ["piqe", "piqe_maps", "to_gray255"]

BLOCK = 16
ACTIVITY_THRESHOLD = 0.1
SEGMENT = 6
SEGMENT_STD_THRESHOLD = 0.1
_C = 1.0  # MSCN stabiliser (0..255 units) and score smoothing constant
_LUMA = np.array([0.298936, 0.587043, 0.114021])  # ITU-R BT.601, as in rgb2gray


def to_gray255(image) -> np.ndarray:
    """An image as float64 (H, W) gray levels rounded to integers in 0..255.

    Args:
        image: torch tensor or numpy array of shape (3, H, W), (H, W, 3), (1, H, W),
            (H, W, 1) or (H, W). Floats are taken as [0, 1] (clipped); uint8 is / 255 and
            uint16 / 65535. A leading axis of size 3 is read as channels first.

    Raises:
        ValueError: another shape, an empty image, or non-finite values.
        TypeError: an unsupported dtype.
    """
    if isinstance(image, torch.Tensor):
        image = image.detach().to("cpu")
        if image.dtype == torch.bfloat16 or image.dtype == torch.float16:
            image = image.float()
        image = image.numpy()
    x = np.asarray(image)
    if x.dtype == np.uint8:
        x = x.astype(np.float64) / 255.0
    elif x.dtype == np.uint16:
        x = x.astype(np.float64) / 65535.0
    elif np.issubdtype(x.dtype, np.floating):
        x = x.astype(np.float64)
    elif x.dtype == np.bool_:
        x = x.astype(np.float64)
    else:
        raise TypeError(f"image must be float in [0, 1], uint8 or uint16, got dtype {x.dtype}")
    if x.ndim == 3 and x.shape[0] in (1, 3):  # channels first (also when ambiguous)
        x = np.moveaxis(x, 0, -1)
    if x.ndim == 3 and x.shape[2] not in (1, 3):
        raise ValueError(f"image must have 1 or 3 channels, got shape {np.shape(image)}")
    if x.ndim not in (2, 3):
        raise ValueError(
            f"image must be (3, H, W), (H, W, 3) or (H, W), got shape {np.shape(image)}"
        )
    if x.size == 0:
        raise ValueError("image is empty")
    if not np.isfinite(x).all():
        raise ValueError("image holds NaN or infinite values")
    # As for an 8-bit file: quantise the channels, then the luma (MATLAB's rgb2gray on uint8).
    x = np.rint(np.clip(x, 0.0, 1.0) * 255.0)
    if x.ndim == 3:
        x = np.rint(x @ _LUMA) if x.shape[2] == 3 else x[:, :, 0]
    return x


def _mscn(gray: np.ndarray) -> np.ndarray:
    blur = lambda a: cv2.GaussianBlur(a, (7, 7), 7 / 6, borderType=cv2.BORDER_REPLICATE)  # noqa: E731
    mu = blur(gray)
    sigma = np.sqrt(np.abs(blur(gray * gray) - mu * mu))
    return (gray - mu) / (sigma + _C)


def piqe_maps(image) -> dict[str, np.ndarray | float]:
    """PIQE score and its block maps.

    Args:
        image: see :func:`to_gray255` (RGB or gray, values in [0, 1]).

    Returns:
        ``{"score": float, "activity": (H, W) bool, "artifacts": (H, W) bool,
        "noise": (H, W) bool}``: the active, noticeably distorted and noisy blocks.
    """
    gray = to_gray255(image)
    h, w = gray.shape
    ph, pw = (-h) % BLOCK, (-w) % BLOCK
    if ph or pw:
        gray = np.pad(gray, ((0, ph), (0, pw)), mode="symmetric")
    mscn = _mscn(gray)
    nh, nw = mscn.shape[0] // BLOCK, mscn.shape[1] // BLOCK
    blocks = mscn.reshape(nh, BLOCK, nw, BLOCK).transpose(0, 2, 1, 3)  # (nh, nw, 16, 16)
    flat = blocks.reshape(nh, nw, -1)
    var = flat.var(axis=-1, ddof=1)
    active = var > ACTIVITY_THRESHOLD

    # Noticeable artifacts: a flat segment of 6 on any of the four block edges.
    edges = np.stack([blocks[..., 0, :], blocks[..., -1, :], blocks[..., :, 0],
                      blocks[..., :, -1]], axis=2)  # (nh, nw, 4, 16)
    seg_std = sliding_window_view(edges, SEGMENT, axis=-1).std(axis=-1, ddof=1)
    artifacts = active & (seg_std < SEGMENT_STD_THRESHOLD).any(axis=(-1, -2))

    # Noise: centre-surround deviation ratio against the block deviation.
    c0 = BLOCK // 2 - 1  # the two centre columns: 7 and 8
    centre = blocks[..., :, c0:c0 + 2].reshape(nh, nw, -1)
    surround = np.concatenate([blocks[..., :, :c0], blocks[..., :, c0 + 2:]], axis=-1)
    surround = surround.reshape(nh, nw, -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = centre.std(axis=-1, ddof=1) / surround.std(axis=-1, ddof=1)
        ratio = np.where(np.isfinite(ratio), ratio, 0.0)
        sd = np.sqrt(var)
        beta = np.abs(sd - ratio) / np.maximum(sd, ratio)
        beta = np.where(np.isfinite(beta), beta, np.inf)
    noise = active & (sd > 2 * beta)

    block_score = np.clip(np.where(artifacts, 1 - var, 0.0) + np.where(noise, var, 0.0), 0, 1)
    n_active = int(active.sum())
    score = 100.0 * (float(block_score[active].sum()) + _C) / (n_active + _C)

    def full(m: np.ndarray) -> np.ndarray:
        return np.kron(m, np.ones((BLOCK, BLOCK), dtype=bool))[:h, :w]

    return {"score": float(score), "activity": full(active), "artifacts": full(artifacts),
            "noise": full(noise)}


def piqe(image) -> float:
    """PIQE no-reference quality score of one image, in [0, 100]; lower = better.

    Args:
        image: (3, H, W) / (H, W, 3) RGB or (H, W) gray, a torch tensor or numpy array,
            floats in [0, 1] (or uint8 / uint16).

    Rough quality scale (MATLAB's, from LIVE): excellent 0-20, good 21-35, fair 36-50,
    poor 51-80, bad 81-100.
    """
    return float(piqe_maps(image)["score"])
