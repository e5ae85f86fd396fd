"""IID-LI's LiDAR intensity densification module (Sato et al., CVPR 2023; docs/reference.md).

A small U-Net on [sparse intensity, mask, RGB] with a sigmoid output. It is trained
jointly with the model by a masked L1 on observed points that were hidden from its
input (``liet.losses.DensificationLoss``), so the task is not the identity.

Registered in ``DENSIFIERS``:

- ``unet`` (options :class:`UNetDensifierOptions`): IID-LI's learned module;
- ``nearest`` (:class:`NearestDensifierOptions`, no keys): no parameters, each pixel takes
  the value of its nearest observed return (:func:`nearest_return_fill`). Not IID-LI's
  design: a control that tells how much of IID-LI's result its learned densifier sets
  (README, "What the study shows", item 13). It computes on the CPU (SciPy's exact
  Euclidean distance transform) and returns the map on the input's device.

Example:
    >>> import torch
    >>> from liet.models.densifier import DensificationUNet
    >>> net = DensificationUNet(width=8)
    >>> lidar, mask, rgb = torch.rand(1, 1, 32, 32), torch.ones(1, 1, 32, 32), torch.rand(1, 3, 32, 32)
    >>> net(lidar, mask, rgb).shape
    torch.Size([1, 1, 32, 32])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from scipy.ndimage import distance_transform_edt
from torch import Tensor, nn

from ._registry import DENSIFIERS
from .config import check_choice, check_min
from .layers import ACTIVATIONS, ConvBlock

__all__ = ["DensificationUNet", "NearestDensifierOptions", "NearestReturnFill", "UNetDensifierOptions",
           "nearest_return_fill"]


class DensificationUNet(nn.Module):
    """Two-level U-Net, ``width`` -> 2 ``width`` -> 4 ``width`` channels, zero padding.

    Args:
        width: channels of the first level.

    Shapes:
        lidar (B, 1, H, W) in [0, 1], mask (B, 1, H, W) in {0, 1}, image (B, 3, H, W) in
        [0, 1], H and W multiples of 4 -> predicted dense intensity (B, 1, H, W) in (0, 1).
    """

    def __init__(self, width: int = 32, activ: str = "relu") -> None:
        super().__init__()
        w = width

        def block(i: int, o: int, stride: int = 1) -> ConvBlock:
            k = 4 if stride == 2 else 3
            return ConvBlock(i, o, k, stride, 1, norm="none", activ=activ, pad_type="zero")

        self.enc0 = nn.Sequential(block(5, w), block(w, w))
        self.enc1 = nn.Sequential(block(w, 2 * w, 2), block(2 * w, 2 * w))
        self.enc2 = nn.Sequential(block(2 * w, 4 * w, 2), block(4 * w, 4 * w))
        self.dec1 = nn.Sequential(block(6 * w, 2 * w), block(2 * w, 2 * w))
        self.dec0 = nn.Sequential(block(3 * w, w), block(w, w))
        self.head = nn.Conv2d(w, 1, 1)

    def forward(self, lidar: Tensor, mask: Tensor, image: Tensor) -> Tensor:
        x0 = self.enc0(torch.cat([lidar * mask, mask, image], 1))
        x1 = self.enc1(x0)
        x2 = self.enc2(x1)
        y1 = self.dec1(torch.cat([F.interpolate(x2, scale_factor=2.0, mode="nearest"), x1], 1))
        y0 = self.dec0(torch.cat([F.interpolate(y1, scale_factor=2.0, mode="nearest"), x0], 1))
        return torch.sigmoid(self.head(y0))


@dataclass
class UNetDensifierOptions:
    """Keys of ``unet``.

    Attributes:
        densifier_width: channels of the first level.
        activ: activation (shared with the generator side).
    """

    densifier_width: int = 32
    activ: str = "relu"

    def validate(self) -> None:
        check_min(self, "densifier_width", 1)
        check_choice(self, "activ", ACTIVATIONS)

    def size_multiple(self) -> int:
        """Two stride-2 levels: H and W must be multiples of 4."""
        return 4


@DENSIFIERS.register(options=UNetDensifierOptions)
def unet(opts: UNetDensifierOptions) -> DensificationUNet:
    """IID-LI's two-level densification U-Net."""
    return DensificationUNet(opts.densifier_width, opts.activ)


def nearest_return_fill(lidar: np.ndarray, mask: np.ndarray, floor: float = 1e-3) -> np.ndarray:
    """Each pixel of a sparse ``(H, W)`` intensity map takes the value of its nearest return
    (``mask`` True; exact Euclidean distance, ties broken by SciPy), clipped to
    ``[floor, 1]``. An empty mask gives 0.5 everywhere. Returns float32 ``(H, W)``.

    Example:
        >>> import numpy as np
        >>> lidar = np.array([[0.2, 0.0, 0.0, 0.9]]); mask = lidar > 0
        >>> print(nearest_return_fill(lidar, mask))
        [[0.2 0.2 0.9 0.9]]
    """
    if not mask.any():
        return np.full(lidar.shape, 0.5, np.float32)
    _, (ii, jj) = distance_transform_edt(~mask, return_indices=True)
    return np.clip(lidar[ii, jj], floor, 1.0).astype(np.float32)


class NearestReturnFill(nn.Module):
    """A densifier without parameters: every pixel takes its nearest return's intensity.

    Shapes:
        lidar (B, 1, H, W) in [0, 1], mask (B, 1, H, W) in {0, 1} (nonzero: observed),
        image (B, 3, H, W) (unused) -> dense intensity (B, 1, H, W) in [1e-3, 1] (the
        floor of :func:`nearest_return_fill`; ``IntrinsicModel.densify`` keeps the observed
        values where the mask is 1), the lidar's dtype and device; an image without returns
        gets 0.5 everywhere. Not differentiable (nothing to train); computed on the CPU.
    """

    def forward(self, lidar: Tensor, mask: Tensor, image: Tensor) -> Tensor:
        values = lidar[:, 0].detach().float().cpu().numpy()
        observed = mask[:, 0].detach().float().cpu().numpy() > 0
        filled = np.stack([nearest_return_fill(v, m) for v, m in zip(values, observed)])
        return torch.from_numpy(filled)[:, None].to(device=lidar.device, dtype=lidar.dtype)


@dataclass
class NearestDensifierOptions:
    """Keys of ``nearest``: none."""

    def validate(self) -> None:
        pass

    def size_multiple(self) -> int:
        """Any size."""
        return 1


@DENSIFIERS.register(options=NearestDensifierOptions)
def nearest(opts: NearestDensifierOptions) -> NearestReturnFill:
    """Nearest-return fill: no parameters (a control for IID-LI's learned module)."""
    return NearestReturnFill()
