"""Loss library of liet: the objectives of LIET, USI3D and IID-LI.

Usable on its own (it imports only torch, kornia, timm and safetensors, never the rest of
liet). Every loss is a function in :mod:`liet.losses.functional` holding the logic and the
input checks, plus a thin :class:`torch.nn.Module` here that stores the options. Albedo,
shade, image and LiDAR values are in ``[0, 1]``; most modules take
``reduction="mean" | "sum" | "none"``.

========================================  ==================================================
module                                    term
========================================  ==================================================
:class:`ImageReconstructionLoss`          ``L_img``, LIET eq. 1 (mean absolute error)
:class:`MaskedL1Loss`                     mean absolute error on masked pixels (sparse maps)
:class:`StyleReconstructionLoss`          ``L_sty``, eq. 2
:class:`ContentReconstructionLoss`        ``L_cnt``, eq. 3
:class:`AdversarialLoss`                  ``L_adv``, eq. 4 (LSGAN or log form)
:class:`PerceptualLoss`                   ``L_VGG``, eq. 5 (VGG-19 features)
:class:`KLDLoss`                          ``L_KLD``, eq. 6
:class:`PhysicalLoss`                     ``L_phy``, eq. 7 (image = albedo x shade)
:class:`AlbedoAlignmentLoss`              ``L_AA``, eq. 8
:class:`LocalAlbedoAlignmentLoss`         ``L_AA`` on log-ratios of nearby LiDAR points only
:class:`SmoothnessLoss`                   multi-scale albedo smoothness (USI3D, IID-LI)
:class:`IntensityConsistencyLoss`         IID-LI gray albedo vs LiDAR intensity
:class:`DensificationLoss`                IID-LI masked L1 on held-out LiDAR points
:class:`WeightedSum`                      ``sum lambda_k L_k`` (eq. 9), per-term logs and the
                                          ``active(term)`` switch (weight 0: not computed)
========================================  ==================================================

Example:
    >>> import torch
    >>> from liet.losses import PhysicalLoss, WeightedSum
    >>> image, albedo, shade = torch.rand(3, 1, 3, 8, 8).unbind(0)
    >>> objective = WeightedSum({"phy": 10.0})
    >>> total, logs = objective({"phy": PhysicalLoss()(image, albedo, shade)})
    >>> list(logs)
    ['phy']
"""

from liet.losses import functional
from liet.losses.adversarial import AdversarialLoss
from liet.losses.albedo_alignment import AlbedoAlignmentLoss
from liet.losses.densification import DensificationLoss
from liet.losses.intensity_consistency import IntensityConsistencyLoss
from liet.losses.kld import KLDLoss
from liet.losses.local_albedo_alignment import LocalAlbedoAlignmentLoss
from liet.losses.perceptual import PerceptualLoss
from liet.losses.physical import PhysicalLoss
from liet.losses.reconstruction import (
    ContentReconstructionLoss,
    ImageReconstructionLoss,
    MaskedL1Loss,
    StyleReconstructionLoss,
)
from liet.losses.smoothness import SmoothnessLoss
from liet.losses.weighted_sum import WeightedSum

__all__ = [
    "AdversarialLoss",
    "AlbedoAlignmentLoss",
    "ContentReconstructionLoss",
    "DensificationLoss",
    "ImageReconstructionLoss",
    "IntensityConsistencyLoss",
    "KLDLoss",
    "LocalAlbedoAlignmentLoss",
    "MaskedL1Loss",
    "PerceptualLoss",
    "PhysicalLoss",
    "SmoothnessLoss",
    "StyleReconstructionLoss",
    "WeightedSum",
    "functional",
]
