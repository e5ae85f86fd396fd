"""Multi-scale albedo smoothness loss (USI3D / IID-LI, the "**" variants of LIET Table 3).

Neighbouring albedo values should agree where the input image suggests the same material:
similar chromaticity and similar intensity. On the image linearised from sRGB
(:func:`kornia.color.rgb_to_linear_rgb`) each pixel gets the features

    r = R / s,   g = G / s,   I = (R + G + B) / 3,   s = R + G + B + eps,

and each of the 8 neighbours ``n`` of a 3 x 3 window the affinity

    w_n = exp(-((r - r_n)^2 + (g - g_n)^2) / sigma_chroma^2) * exp(-(I - I_n)^2 / sigma_intensity^2)

with ``sigma_chroma = 0.025`` and ``sigma_intensity = 0.1``. One scale's loss is

    L = sum_n mean(w_n * |A - A_n|) / (8 C)

for an albedo ``A`` with ``C`` channels (the mean runs over batch, channels and pixels),
and the loss is ``sum_k lambda_k L_k`` over 4 scales made by stride-2 subsampling of both
image and albedo, ``lambda = (1, 1/2, 1/3, 1/4)``. The affinities are computed from the
image without gradient.

**Borders**: only in-bounds neighbour pairs are compared; no padding. For a neighbour offset
``n`` the mean runs over the pixels whose neighbour ``n`` lies inside the map, so border
pixels are neither dropped nor paired with padded values. An offset without any in-bounds
pair (in a map 1 pixel high or wide) contributes 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import kornia
import torch
from torch import Tensor, nn

from liet.losses._utils import (
    Reduction,
    check_batch_spatial,
    check_reduction,
    check_shape,
    format_shape,
    reduce,
)

__all__ = ["SmoothnessLoss", "smoothness_loss", "smoothness_weights"]

DEFAULT_SCALE_WEIGHTS: tuple[float, ...] = (1.0, 1.0 / 2.0, 1.0 / 3.0, 1.0 / 4.0)

_OFFSETS = tuple((dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dy, dx) != (0, 0))
# Offsets n and -n pair up the same pixels (and w, |A - A_n| are symmetric), with the same
# tensor layout: the loss computes the 4 "forward" offsets and counts each twice.
_HALF_OFFSETS = ((0, 1), (1, -1), (1, 0), (1, 1))


def _pair_slices(size: int, offset: int) -> tuple[slice, slice]:
    """Slices of the centres and of their neighbours at ``offset`` along one axis."""
    if offset >= 0:
        return slice(0, size - offset), slice(offset, size)
    return slice(-offset, size), slice(0, size + offset)


def _shifted_pairs(x: Tensor, dy: int, dx: int) -> tuple[Tensor, Tensor]:
    """Centre and neighbour views of ``x`` (``(..., H, W)``) for the in-bounds pairs."""
    ys, yn = _pair_slices(x.shape[-2], dy)
    xs, xn = _pair_slices(x.shape[-1], dx)
    return x[..., ys, xs], x[..., yn, xn]


def smoothness_weights(
    image: Tensor,
    sigma_chroma: float = 0.025,
    sigma_intensity: float = 0.1,
    eps: float = 1e-6,
) -> list[Tensor]:
    """Affinities ``w_n`` of the 8 neighbours of each pixel, from an sRGB image.

    Args:
        image: sRGB image ``(B, 3, H, W)`` in ``[0, 1]``; used without gradient.
        sigma_chroma: scale of the chromaticity difference.
        sigma_intensity: scale of the intensity difference.
        eps: added to ``R + G + B`` before dividing.

    Returns:
        8 tensors, one per neighbour offset ``(dy, dx)`` in row-major order of the 3 x 3
        window without its centre; the one for ``(dy, dx)`` has shape
        ``(B, 1, H - |dy|, W - |dx|)`` and holds the affinity of pixel ``(y, x)`` with
        ``(y + dy, x + dx)`` for every in-bounds pair, in ``(0, 1]``.

    Example:
        >>> import torch
        >>> w = smoothness_weights(torch.full((1, 3, 2, 3), 0.5))
        >>> len(w), tuple(w[0].shape), bool((w[0] == 1).all())
        (8, (1, 1, 1, 2), True)
    """
    check_shape(image, "image", ("B", 3, "H", "W"))
    return _weights(image, _OFFSETS, sigma_chroma, sigma_intensity, eps)


def _weights(
    image: Tensor,
    offsets: tuple[tuple[int, int], ...],
    sigma_chroma: float,
    sigma_intensity: float,
    eps: float,
) -> list[Tensor]:
    with torch.no_grad():
        linear = kornia.color.rgb_to_linear_rgb(image.detach())
        total = linear.sum(dim=1, keepdim=True)
        chroma = linear[:, :2] / (total + eps)
        intensity = total / 3.0
        weights = []
        for dy, dx in offsets:
            c, n = _shifted_pairs(chroma, dy, dx)
            i, i_n = _shifted_pairs(intensity, dy, dx)
            d_chroma = (c - n).square().sum(dim=1, keepdim=True) / sigma_chroma**2
            d_intensity = (i - i_n).square() / sigma_intensity**2
            weights.append(torch.exp(-(d_chroma + d_intensity)))
    return weights


def _single_scale(albedo: Tensor, image: Tensor, sc: float, si: float, eps: float) -> Tensor:
    """Per-sample loss ``(B,)`` of one scale."""
    total = albedo.new_zeros(albedo.shape[0])
    weights = _weights(image, _HALF_OFFSETS, sc, si, eps)
    for (dy, dx), w in zip(_HALF_OFFSETS, weights):
        if w.numel() == 0:  # no in-bounds pair for this offset (a 1-pixel high or wide map)
            continue
        a, a_n = _shifted_pairs(albedo, dy, dx)
        total = total + (w * (a - a_n).abs()).mean(dim=(1, 2, 3))
    return 2.0 * total / (len(_OFFSETS) * albedo.shape[1])


def smoothness_loss(
    albedo: Tensor,
    image: Tensor,
    scale_weights: Sequence[float] = DEFAULT_SCALE_WEIGHTS,
    sigma_chroma: float = 0.025,
    sigma_intensity: float = 0.1,
    eps: float = 1e-6,
    reduction: Reduction = "mean",
) -> Tensor:
    r"""Multi-scale albedo smoothness guided by the image (see the module docstring).

    Args:
        albedo: albedo ``(B, C, H, W)`` (``C`` = 3 normally) in ``[0, 1]``.
        image: sRGB input image ``(B, 3, H, W)`` in ``[0, 1]``; guides the affinities only.
        scale_weights: one weight per scale, finest first; scale ``k`` subsamples both maps
            with stride ``2**k``. The coarsest scale must keep more than one pixel.
        sigma_chroma: scale of the chromaticity difference (0.025).
        sigma_intensity: scale of the intensity difference (0.1).
        eps: added to ``R + G + B`` before dividing.
        reduction: ``"mean"`` (default) | ``"sum"`` (over the batch) | ``"none"`` (per-sample
            losses ``(B,)``, whose mean is the ``"mean"`` value).

    Returns:
        A scalar, or ``(B,)`` for ``reduction="none"``.

    Raises:
        ValueError: on bad shapes, an image too small for the number of scales, or an empty
            ``scale_weights``.

    Example:
        >>> import torch
        >>> image = torch.rand(1, 3, 16, 16)
        >>> smoothness_loss(torch.full((1, 3, 16, 16), 0.3), image)
        tensor(0.)
        >>> albedo = torch.tensor([[[[0.0, 1.0]]]]).expand(1, 3, 2, 2)
        >>> smoothness_loss(albedo, torch.full((1, 3, 2, 2), 0.5), scale_weights=(1.0,))
        tensor(0.2500)
    """
    check_reduction(reduction)
    check_shape(albedo, "albedo", ("B", "C", "H", "W"))
    check_shape(image, "image", ("B", 3, "H", "W"))
    check_batch_spatial(image, albedo, "image", "albedo")
    weights_k = [float(w) for w in scale_weights]
    if not weights_k:
        raise ValueError("scale_weights must name at least one scale")
    stride = 2 ** (len(weights_k) - 1)
    height, width = image.shape[-2:]
    if math.ceil(height / stride) < 2 and math.ceil(width / stride) < 2:
        raise ValueError(
            f"smoothness_loss with {len(weights_k)} scales needs H or W > {stride} so the "
            f"coarsest scale keeps a neighbour pair, got image {format_shape(image.shape)}"
        )

    per_sample = albedo.new_zeros(albedo.shape[0])
    for k, lam in enumerate(weights_k):
        step = 2**k
        if lam == 0.0:
            continue
        per_sample = per_sample + lam * _single_scale(
            albedo[..., ::step, ::step],
            image[..., ::step, ::step],
            sigma_chroma,
            sigma_intensity,
            eps,
        )
    return reduce(per_sample, reduction)


class SmoothnessLoss(nn.Module):
    """Module form of :func:`smoothness_loss` (multi-scale albedo smoothness).

    Call as ``loss(albedo, image)``, both ``(B, 3, H, W)`` in ``[0, 1]``.

    Args:
        scale_weights: one weight per scale, finest first (default ``(1, 1/2, 1/3, 1/4)``).
        sigma_chroma: scale of the chromaticity difference (0.025).
        sigma_intensity: scale of the intensity difference (0.1).
        eps: added to ``R + G + B`` before dividing.
        reduction: ``"mean"`` (default) | ``"sum"`` | ``"none"``.

    Example:
        >>> import torch
        >>> image = torch.rand(2, 3, 32, 32)
        >>> albedo = torch.rand(2, 3, 32, 32, requires_grad=True)
        >>> SmoothnessLoss()(albedo, image).backward()
        >>> albedo.grad.shape
        torch.Size([2, 3, 32, 32])
    """

    def __init__(
        self,
        scale_weights: Sequence[float] = DEFAULT_SCALE_WEIGHTS,
        sigma_chroma: float = 0.025,
        sigma_intensity: float = 0.1,
        eps: float = 1e-6,
        reduction: Reduction = "mean",
    ) -> None:
        super().__init__()
        check_reduction(reduction)
        self.scale_weights = tuple(float(w) for w in scale_weights)
        if not self.scale_weights:
            raise ValueError("scale_weights must name at least one scale")
        self.sigma_chroma = sigma_chroma
        self.sigma_intensity = sigma_intensity
        self.eps = eps
        self.reduction = reduction

    def forward(self, albedo: Tensor, image: Tensor) -> Tensor:
        return smoothness_loss(
            albedo,
            image,
            self.scale_weights,
            self.sigma_chroma,
            self.sigma_intensity,
            self.eps,
            self.reduction,
        )

    def extra_repr(self) -> str:
        return (
            f"scale_weights={self.scale_weights}, sigma_chroma={self.sigma_chroma}, "
            f"sigma_intensity={self.sigma_intensity}, eps={self.eps}, "
            f"reduction={self.reduction!r}"
        )
