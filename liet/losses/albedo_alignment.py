"""Albedo-alignment loss ``L_AA`` (LIET eq. 8, Fig. 5).

Aligns the albedo inferred from the image, ``x_RI``, to the one inferred from the LiDAR
intensity, ``x_RL``, on the pixels with a LiDAR return ``m_L``::

    L_AA = || In(gray(x_RI) * m_L) - In(gray(stopgrad(x_RL)) * m_L) ||_1

``gray`` is ITU-R BT.601 luma (:func:`kornia.color.rgb_to_grayscale`), because LiDAR
intensity has no hue; ``In`` is instance normalisation (per sample and channel, zero mean
and unit variance over ``H, W``) so only the relative albedo pattern is compared, not its
scale; the stop-gradient makes the image path follow the LiDAR path (which is independent
of sunlight and cast shadows), never the reverse. The three steps are switches for the
ablations of LIET's Table 4.

Statistics and averaging (``masked_statistics``):

* ``False`` (default, eq. 8 as written): the normalisation statistics are taken over all
  ``H x W`` pixels of the masked maps (masked-out pixels are 0 there) and the L1 distance
  is averaged over all pixels. Masked-out input values never matter.
* ``True``: statistics over the masked pixels only, and the distance is averaged over the
  masked pixels only (pooled over the batch). The loss is then invariant to any positive
  affine change of either albedo, whatever the mask.

An empty mask gives 0 and a zero (finite) gradient in both settings: ``eps`` sits inside
the square root of the variance.
"""

from __future__ import annotations

import kornia
from torch import Tensor, nn

from liet.losses._utils import (
    Reduction,
    check_albedo_pair,
    check_reduction,
    instance_normalize,
    masked_reduce,
    reduce,
)

__all__ = ["AlbedoAlignmentLoss", "albedo_alignment_loss"]


def albedo_alignment_loss(
    albedo_from_image: Tensor,
    albedo_from_lidar: Tensor,
    mask: Tensor,
    instance_norm: bool = True,
    grayscale: bool = True,
    masked_statistics: bool = False,
    eps: float = 1e-5,
    reduction: Reduction = "mean",
) -> Tensor:
    r"""Albedo-alignment loss ``L_AA`` (LIET eq. 8).

    Args:
        albedo_from_image: albedo of the image-encoder path ``x_RI``, ``(B, 3, H, W)`` RGB or
            ``(B, 1, H, W)`` gray, in ``[0, 1]``. Receives the gradient.
        albedo_from_lidar: albedo of the LiDAR-encoder path ``x_RL``, same shape, in
            ``[0, 1]``. Detached: no gradient reaches it.
        mask: LiDAR-presence mask ``m_L`` ``(B, 1, H, W)`` with values in ``{0, 1}`` (bool
            accepted).
        instance_norm: normalise each map per sample and channel before comparing.
        grayscale: compare BT.601 gray levels; ``False`` compares the 3 channels (1-channel
            inputs are compared as they are either way).
        masked_statistics: take the normalisation statistics, and the mean of the distance,
            over masked pixels only (see the module docstring).
        eps: added to the variance inside the square root.
        reduction: ``"mean"`` (default; over all pixels, or over masked pixels with
            ``masked_statistics``) | ``"sum"`` | ``"none"`` (the ``(B, C', H, W)`` distance
            map, ``C'`` = 1 with gray scale; zero off the mask with ``masked_statistics``).

    Returns:
        A scalar, or the distance map for ``reduction="none"``.

    Raises:
        ValueError: if the albedos differ in shape or are not ``(B, 3|1, H, W)``, or the mask
            is not ``(B, 1, H, W)`` with the albedos' ``B, H, W``.

    Example:
        >>> import torch
        >>> x_ri = torch.rand(2, 3, 8, 8)
        >>> mask = torch.ones(2, 1, 8, 8)
        >>> loss = albedo_alignment_loss(x_ri, 2.0 * x_ri + 0.1, mask)  # affine in gray
        >>> bool(loss < 1e-3)
        True
        >>> albedo_alignment_loss(x_ri, x_ri.flip(-1), torch.zeros(2, 1, 8, 8))
        tensor(0.)
    """
    check_reduction(reduction)
    if not eps > 0:
        raise ValueError(f"eps must be positive, got {eps}")
    mask = check_albedo_pair(albedo_from_image, albedo_from_lidar, mask)

    maps = []
    for albedo in (albedo_from_image, albedo_from_lidar.detach()):
        if grayscale and albedo.shape[1] == 3:
            albedo = kornia.color.rgb_to_grayscale(albedo)
        x = albedo * mask
        if instance_norm:
            x = instance_normalize(x, eps, mask if masked_statistics else None)
        maps.append(x)
    distance = (maps[0] - maps[1]).abs()
    if masked_statistics:
        return masked_reduce(distance, mask, reduction)
    return reduce(distance, reduction)


class AlbedoAlignmentLoss(nn.Module):
    """Module form of :func:`albedo_alignment_loss` (``L_AA``, LIET eq. 8).

    Call as ``loss(albedo_from_image, albedo_from_lidar, mask)``.

    Args:
        instance_norm: instance-normalise before comparing (Table 4: "w/o In" is ``False``).
        grayscale: compare gray levels (Table 4: "w/o gray scale" is ``False``).
        masked_statistics: statistics and mean over masked pixels only.
        eps: added to the variance inside the square root.
        reduction: ``"mean"`` (default) | ``"sum"`` | ``"none"``.

    Example:
        >>> import torch
        >>> loss = AlbedoAlignmentLoss(masked_statistics=True)
        >>> x_ri = torch.rand(1, 3, 4, 4, requires_grad=True)
        >>> x_rl = torch.rand(1, 3, 4, 4, requires_grad=True)
        >>> loss(x_ri, x_rl, torch.rand(1, 1, 4, 4) > 0.5).backward()
        >>> x_ri.grad is not None, x_rl.grad is None
        (True, True)
    """

    def __init__(
        self,
        instance_norm: bool = True,
        grayscale: bool = True,
        masked_statistics: bool = False,
        eps: float = 1e-5,
        reduction: Reduction = "mean",
    ) -> None:
        super().__init__()
        check_reduction(reduction)
        if not eps > 0:
            raise ValueError(f"eps must be positive, got {eps}")
        self.instance_norm = instance_norm
        self.grayscale = grayscale
        self.masked_statistics = masked_statistics
        self.eps = eps
        self.reduction = reduction

    def forward(self, albedo_from_image: Tensor, albedo_from_lidar: Tensor, mask: Tensor) -> Tensor:
        return albedo_alignment_loss(
            albedo_from_image,
            albedo_from_lidar,
            mask,
            instance_norm=self.instance_norm,
            grayscale=self.grayscale,
            masked_statistics=self.masked_statistics,
            eps=self.eps,
            reduction=self.reduction,
        )

    def extra_repr(self) -> str:
        return (
            f"instance_norm={self.instance_norm}, grayscale={self.grayscale}, "
            f"masked_statistics={self.masked_statistics}, eps={self.eps}, "
            f"reduction={self.reduction!r}"
        )
