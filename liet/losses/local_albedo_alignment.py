"""Local albedo alignment: L_AA on the ratios between nearby LiDAR points only.

LIET's albedo-alignment loss (LIET paper, eq. 8) compares the *whole* instance-normalised
albedo maps of the image path ``x_RI`` and the LiDAR path ``x_RL`` on the LiDAR points. A
LiDAR measures near-infrared reflectance: across a cast-shadow edge on one material it stays
flat (the laser is its own light), but across a material edge its contrast may differ from
the visible one (vegetation is bright in the near infrared and dark in the visible). The
local forms use only what the LiDAR is trustworthy about, the log-ratios between points at
most ``radius`` pixels apart, both observed::

    d_I(p, q) = log g(x_RI)(p) - log g(x_RI)(q)          g = gray (BT.601), clamped to eps
    d_L(p, q) = log g(x_RL)(p) - log g(x_RL)(q)          x_RL: stop-gradient

    "ratio":  L = mean over pairs of |d_I - d_L|
    "flat":   L = sum_pairs w |d_I| / sum_pairs w,   w = exp(-(d_L / sigma)^2)

``"ratio"`` asks the image path to reproduce the LiDAR path's local contrasts (right for a
sensor that sees visible albedo, wrong across material edges otherwise); ``"flat"`` only asks
it to be flat where the LiDAR path is flat (no shadow edge survives on one material) and
leaves material edges (``|d_L| >> sigma``, weight ~0) to the rest of the objective. Both are
invariant to a positive scale of either albedo.

Pairs: every offset ``(dy, dx)`` with ``0 <= dy <= radius``, ``|dx| <= radius`` and
``(dy, dx) > (0, 0)`` in row-major order, i.e. each unordered pair once.
"""

from __future__ import annotations

from typing import Literal

import kornia
import torch
from torch import Tensor, nn

from liet.losses._utils import (
    Reduction,
    check_albedo_pair,
    check_reduction,
)

__all__ = ["LocalAlbedoAlignmentLoss", "local_albedo_alignment_loss", "neighbour_offsets"]

LocalMode = Literal["ratio", "flat"]


def neighbour_offsets(radius: int) -> list[tuple[int, int]]:
    """The ``(dy, dx)`` offsets of the module docstring (each unordered pair once).

    Example:
        >>> neighbour_offsets(1)
        [(0, 1), (1, -1), (1, 0), (1, 1)]
    """
    if radius < 1:
        raise ValueError(f"radius must be >= 1, got {radius}")
    return [(dy, dx) for dy in range(radius + 1) for dx in range(-radius, radius + 1)
            if dy > 0 or dx > 0]


def _pair_views(x: Tensor, dy: int, dx: int) -> tuple[Tensor, Tensor]:
    """``(x[p], x[p + (dy, dx)])`` for every ``p`` where both lie inside the map."""
    h, w = x.shape[-2:]
    x0, x1 = max(0, -dx), w - max(0, dx)
    a = x[..., 0:h - dy, x0:x1]
    b = x[..., dy:h, x0 + dx:x1 + dx]
    return a, b


def local_albedo_alignment_loss(
    albedo_from_image: Tensor,
    albedo_from_lidar: Tensor,
    mask: Tensor,
    mode: LocalMode = "flat",
    radius: int = 3,
    sigma: float = 0.1,
    grayscale: bool = True,
    eps: float = 1e-3,
    reduction: Reduction = "mean",
) -> Tensor:
    r"""Local albedo alignment (see the module docstring).

    Args:
        albedo_from_image: ``x_RI``, ``(B, 3, H, W)`` or ``(B, 1, H, W)`` in ``[0, 1]``;
            receives the gradient.
        albedo_from_lidar: ``x_RL``, same shape, in ``[0, 1]``; detached.
        mask: LiDAR points ``(B, 1, H, W)`` in ``{0, 1}`` (bool accepted).
        mode: ``"flat"`` (flat where the LiDAR path is flat) or ``"ratio"`` (match the
            LiDAR path's log-ratios).
        radius: largest pixel offset of a pair, per axis.
        sigma: log-ratio scale of the ``"flat"`` weights (0.1 = about a 10 % contrast).
        grayscale: compare BT.601 gray levels; ``False`` compares each channel.
        eps: albedos are clamped to ``[eps, 1]`` before the logarithm.
        reduction: ``"mean"`` (default; the weighted mean over the pairs) | ``"sum"`` (the
            weighted sum) | ``"none"`` (a ``(B, C', H, W)`` map holding, at each point ``p``,
            the weighted distances of its pairs ``(p, p + offset)``; ``C'`` = 1 in gray).

    Returns:
        A scalar (or the map); 0 (with a zero gradient) when no pair of points exists.

    Raises:
        ValueError: on the shapes of :func:`~liet.losses.albedo_alignment_loss`, an unknown
            ``mode`` or non-positive ``radius`` / ``sigma`` / ``eps``.

    Example:
        >>> import torch
        >>> g = torch.Generator().manual_seed(0)
        >>> x_rl = torch.rand(1, 3, 16, 16, generator=g) * 0.8 + 0.1
        >>> mask = torch.ones(1, 1, 16, 16)
        >>> loss = local_albedo_alignment_loss(0.5 * x_rl, x_rl, mask, mode="ratio")
        >>> bool(loss < 1e-5)  # a global scale is free
        True
        >>> shadowed = x_rl.clone(); shadowed[..., 8:] *= 0.3   # a "shadow" on the image side
        >>> bool(local_albedo_alignment_loss(shadowed, x_rl, mask, mode="ratio") > loss)
        True
    """
    if mode not in ("ratio", "flat"):
        raise ValueError(f"mode must be 'ratio' or 'flat', got {mode!r}")
    check_reduction(reduction)
    for name, v in (("sigma", sigma), ("eps", eps)):
        if not v > 0:
            raise ValueError(f"{name} must be positive, got {v}")
    offsets = neighbour_offsets(radius)
    mask = check_albedo_pair(albedo_from_image, albedo_from_lidar, mask)

    logs = []
    for albedo in (albedo_from_image, albedo_from_lidar.detach()):
        if grayscale and albedo.shape[1] == 3:
            albedo = kornia.color.rgb_to_grayscale(albedo)
        if albedo.dtype in (torch.float16, torch.bfloat16):  # logs of small ratios need fp32
            albedo = albedo.float()
        logs.append(albedo.clamp(eps, 1.0).log())
    log_i, log_l = logs
    m = mask.to(log_i.dtype)
    num = log_i.new_zeros(())
    den = log_i.new_zeros(())
    per_point = torch.zeros_like(log_i) if reduction == "none" else None
    for dy, dx in offsets:
        ia, ib = _pair_views(log_i, dy, dx)
        la, lb = _pair_views(log_l, dy, dx)
        ma, mb = _pair_views(m, dy, dx)
        both = ma * mb
        d_i, d_l = ia - ib, la - lb
        if mode == "ratio":
            weight = both.expand_as(d_i)
            dist = weight * (d_i - d_l).abs()
        else:
            weight = both * torch.exp(-(d_l / sigma) ** 2)
            dist = weight * d_i.abs()
        num = num + dist.sum()
        den = den + weight.sum()
        if per_point is not None:
            _pair_views(per_point, dy, dx)[0].add_(dist)
    if per_point is not None:
        return per_point
    return num if reduction == "sum" else num / den.clamp_min(1e-12)


class LocalAlbedoAlignmentLoss(nn.Module):
    """Module form of :func:`local_albedo_alignment_loss`.

    Call as ``loss(albedo_from_image, albedo_from_lidar, mask)``.

    Example:
        >>> import torch
        >>> loss = LocalAlbedoAlignmentLoss(mode="flat")
        >>> x_ri = torch.rand(1, 3, 8, 8, requires_grad=True)
        >>> x_rl = torch.rand(1, 3, 8, 8, requires_grad=True)
        >>> loss(x_ri, x_rl, torch.ones(1, 1, 8, 8)).backward()
        >>> x_ri.grad is not None, x_rl.grad is None
        (True, True)
    """

    def __init__(self, mode: LocalMode = "flat", radius: int = 3, sigma: float = 0.1,
                 grayscale: bool = True, eps: float = 1e-3, reduction: Reduction = "mean") -> None:
        super().__init__()
        check_reduction(reduction)
        self.reduction = reduction
        if mode not in ("ratio", "flat"):
            raise ValueError(f"mode must be 'ratio' or 'flat', got {mode!r}")
        neighbour_offsets(radius)  # checks it
        for name, v in (("sigma", sigma), ("eps", eps)):
            if not v > 0:
                raise ValueError(f"{name} must be positive, got {v}")
        self.mode, self.radius, self.sigma = mode, radius, sigma
        self.grayscale, self.eps = grayscale, eps

    def forward(self, albedo_from_image: Tensor, albedo_from_lidar: Tensor, mask: Tensor) -> Tensor:
        return local_albedo_alignment_loss(albedo_from_image, albedo_from_lidar, mask,
                                           self.mode, self.radius, self.sigma,
                                           self.grayscale, self.eps, self.reduction)

    def extra_repr(self) -> str:
        return (f"mode={self.mode!r}, radius={self.radius}, sigma={self.sigma}, "
                f"grayscale={self.grayscale}, eps={self.eps}, reduction={self.reduction!r}")
