"""Functional forms of the liet losses: plain functions holding the logic and input checks.

Each function has a thin module counterpart in :mod:`liet.losses` that stores the options
(e.g. :func:`albedo_alignment_loss` and :class:`liet.losses.AlbedoAlignmentLoss`).

Example:
    >>> import torch
    >>> import liet.losses.functional as LF
    >>> x = torch.rand(1, 3, 8, 8)
    >>> LF.physical_loss(x, x, torch.ones_like(x))
    tensor(0.)
"""

from liet.losses.adversarial import (
    adversarial_discriminator_loss,
    adversarial_generator_loss,
    adversarial_loss,
)
from liet.losses.albedo_alignment import albedo_alignment_loss
from liet.losses.densification import densification_loss
from liet.losses.intensity_consistency import intensity_consistency_loss
from liet.losses.kld import kld_loss
from liet.losses.local_albedo_alignment import local_albedo_alignment_loss
from liet.losses.perceptual import perceptual_loss
from liet.losses.physical import physical_loss
from liet.losses.reconstruction import (
    content_reconstruction_loss,
    image_reconstruction_loss,
    masked_l1_loss,
    style_reconstruction_loss,
)
from liet.losses.smoothness import smoothness_loss, smoothness_weights
from liet.losses.weighted_sum import weighted_sum

__all__ = [
    "adversarial_discriminator_loss",
    "adversarial_generator_loss",
    "adversarial_loss",
    "albedo_alignment_loss",
    "local_albedo_alignment_loss",
    "content_reconstruction_loss",
    "densification_loss",
    "image_reconstruction_loss",
    "intensity_consistency_loss",
    "kld_loss",
    "masked_l1_loss",
    "perceptual_loss",
    "physical_loss",
    "smoothness_loss",
    "smoothness_weights",
    "style_reconstruction_loss",
    "weighted_sum",
]
