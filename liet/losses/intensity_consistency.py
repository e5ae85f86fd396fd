"""Intensity consistency loss of IID-LI (Sato et al., CVPR 2023).

LiDAR intensity measures surface reflectance at the laser's wavelength, independent of
sunlight, so the gray-scaled albedo should follow it on the pixels with a LiDAR return:
``mean over observed points of |gray(x_RI) - x_L|`` (liet's reading of the abstract,
docs/reference.md sec. 7). With ``normalize=True`` both maps are first instance-normalised
per image over the observed points, so only their relative pattern is compared.

A LiDAR measures *linear* reflectance, while albedos are usually stored gamma-encoded, like
the images they come from (a pure 2.2 power in the embedded data, close to it for sRGB).
``albedo_gamma`` decodes the albedo (``albedo ** albedo_gamma``) before the comparison; at 1
(the default) it is compared as given. On the embedded data's ideal sensor, which holds the
gray linear albedo, the true albedo files score 0.24 as given and 0.005 decoded with 2.2
(README, "What the study shows", item 14; `benchmarks/ic_on_true_albedo.py`).
"""

from __future__ import annotations

import kornia
from torch import Tensor, nn

from liet.losses._utils import (
    Reduction,
    check_batch_spatial,
    check_mask,
    check_reduction,
    check_shape,
    decode_gamma,
    instance_normalize,
    masked_reduce,
)

__all__ = ["IntensityConsistencyLoss", "intensity_consistency_loss"]


def intensity_consistency_loss(
    albedo: Tensor,
    lidar: Tensor,
    mask: Tensor,
    normalize: bool = False,
    eps: float = 1e-5,
    reduction: Reduction = "mean",
    albedo_gamma: float = 1.0,
) -> Tensor:
    r"""Masked L1 between the gray-scaled albedo and the LiDAR intensity.

    Args:
        albedo: albedo ``(B, 3, H, W)`` (gray-scaled with BT.601 luma,
            :func:`kornia.color.rgb_to_grayscale`) or ``(B, 1, H, W)``, in ``[0, 1]``.
        lidar: LiDAR intensity ``(B, 1, H, W)`` in ``[0, 1]``; values off the mask are ignored.
        mask: observed points ``(B, 1, H, W)`` in ``{0, 1}`` (bool accepted).
        normalize: instance-normalise both maps per image over the observed points
            (zero mean, unit variance; ``eps`` inside the square root) before comparing.
        eps: added to the variance inside the square root when ``normalize``.
        reduction: ``"mean"`` (default; over the observed points of the whole batch) |
            ``"sum"`` | ``"none"`` (the ``(B, 1, H, W)`` distance map, zero off the mask).
        albedo_gamma: the albedo is raised to this power (clamped to >= 1e-6 first) before
            it is gray-scaled: 2.2 decodes a gamma-2.2 albedo to the linear reflectance a
            LiDAR measures; 1 (default) compares it as given.

    Returns:
        A scalar, or the distance map for ``reduction="none"``; 0 with a zero gradient when
        the mask is empty.

    Raises:
        ValueError: on shapes other than the above or mismatched ``B, H, W``, or an
            ``albedo_gamma`` or ``eps`` that is not positive.

    Example:
        >>> import torch
        >>> albedo = torch.full((1, 3, 1, 2), 0.5)
        >>> lidar = torch.tensor([[[[0.25, 1.0]]]])
        >>> intensity_consistency_loss(albedo, lidar, torch.tensor([[[[1.0, 0.0]]]]))
        tensor(0.2500)
        >>> intensity_consistency_loss(albedo, lidar, torch.tensor([[[[1.0, 0.0]]]]), albedo_gamma=2.0)
        tensor(0.)
    """
    check_reduction(reduction)
    if not eps > 0:
        raise ValueError(f"eps must be positive, got {eps}")
    if not albedo_gamma > 0:
        raise ValueError(f"albedo_gamma must be positive, got {albedo_gamma}")
    check_shape(albedo, "albedo", ("B", 3, "H", "W"), ("B", 1, "H", "W"))
    check_shape(lidar, "lidar", ("B", 1, "H", "W"))
    mask = check_mask(mask, "mask", albedo, ("B", 1, "H", "W"))
    check_batch_spatial(albedo, lidar, "albedo", "lidar")
    check_batch_spatial(albedo, mask, "albedo", "mask")

    albedo = decode_gamma(albedo, albedo_gamma)
    gray = kornia.color.rgb_to_grayscale(albedo) if albedo.shape[1] == 3 else albedo
    if normalize:
        gray = instance_normalize(gray * mask, eps, mask)
        lidar = instance_normalize(lidar * mask, eps, mask)
    return masked_reduce((gray - lidar).abs(), mask, reduction)


class IntensityConsistencyLoss(nn.Module):
    """Module form of :func:`intensity_consistency_loss` (IID-LI).

    Call as ``loss(albedo, lidar, mask)``.

    Args:
        normalize: instance-normalise both maps over the observed points first.
        eps: added to the variance inside the square root when ``normalize``.
        reduction: ``"mean"`` (default) | ``"sum"`` | ``"none"``.
        albedo_gamma: decode the albedo as ``albedo ** albedo_gamma`` first (1: as given).

    Example:
        >>> import torch
        >>> lidar = torch.rand(2, 1, 8, 8)
        >>> albedo = (0.5 * lidar + 0.25).expand(2, 3, 8, 8)
        >>> mask = torch.rand(2, 1, 8, 8) > 0.3
        >>> bool(IntensityConsistencyLoss(normalize=True)(albedo, lidar, mask) < 1e-3)
        True
    """

    def __init__(
        self, normalize: bool = False, eps: float = 1e-5, reduction: Reduction = "mean",
        albedo_gamma: float = 1.0,
    ) -> None:
        super().__init__()
        check_reduction(reduction)
        if not eps > 0:
            raise ValueError(f"eps must be positive, got {eps}")
        if not albedo_gamma > 0:
            raise ValueError(f"albedo_gamma must be positive, got {albedo_gamma}")
        self.normalize = normalize
        self.eps = eps
        self.reduction = reduction
        self.albedo_gamma = albedo_gamma

    def forward(self, albedo: Tensor, lidar: Tensor, mask: Tensor) -> Tensor:
        return intensity_consistency_loss(
            albedo, lidar, mask, self.normalize, self.eps, self.reduction, self.albedo_gamma
        )

    def extra_repr(self) -> str:
        return (f"normalize={self.normalize}, eps={self.eps}, reduction={self.reduction!r}, "
                f"albedo_gamma={self.albedo_gamma}")
