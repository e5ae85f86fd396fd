"""IID-LI's objective (Sato et al., CVPR 2023; docs/reference.md).

IID-LI is "completely shared": domain I is the RGB image together with the densified
LiDAR intensity (4 channels, built by ``model.prepare_image(image, lidar, mask)``), so
its image generator reconstructs both, and every USI3D term (:mod:`.usi3d`, same
weights, smoothness on as in the original) works on that 4-channel domain. The physical
and smoothness terms use the RGB part. Two terms are added:

- ``ic`` (1): intensity consistency, masked L1 between gray(x_RI) and the LiDAR intensity
  on the observed points (``ic_normalize``: per-image instance normalisation first;
  ``lidar_gamma``: x_RI is decoded to linear light, ``x_RI ** lidar_gamma``, before it is
  compared, as in LIET's objective: a LiDAR measures linear reflectance and the albedos are
  gamma-encoded like the images; 1, the default, compares x_RI as it is);
- ``dense`` (1): the densification module's loss. A random ``holdout`` share of the
  observed points is hidden from the module's input and it is scored on those points
  only (masked L1), so the task is not the identity.

Decisions:

- The main networks see the densification of *all* observed points, exactly as at
  inference; the held-out densification is a second, separate pass of the U-Net. The
  module's three passes per iteration (one in the D step, two with their backward in the
  G step; 3.9 GFLOP per forward at crop 128, ``benchmarks/bench.py``'s per-call figures)
  cost about 27 GFLOP: 1.6 % of the paper-size iteration's 1,658 GFLOP, 20 % of the
  quick preset's 136 (``benchmarks/flops.py``). Both passes are trained jointly with the
  model: the I-domain terms reach the densifier through the first pass. With
  ``dense_detach`` the first pass enters the main networks detached, so only the
  ``dense`` term trains the module: jointly trained, the image reconstruction and the
  cycles back to domain I (weight 10 each, their target built from the same pass)
  outweigh ``dense`` (weight 1), and the quick preset's densifier unlearns the
  interpolation (measured: README, "What the study shows", item 13).
- Domain I's network input and its [0, 1] reconstruction target are built from one
  densifier pass: ``x_I01 = cat(RGB, model.densify(lidar, mask, RGB))`` and
  ``x_I = model.to_network(x_I01)``, which is what ``model.prepare_image`` computes
  (a test asserts the two agree); the discriminator step calls ``prepare_image``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from liet.losses import DensificationLoss, IntensityConsistencyLoss
from liet.models import IntrinsicModel

from .base import Terms
from .usi3d import USI3DLossConfig, USI3DObjective

__all__ = ["IIDLILossConfig", "IIDLIObjective"]


@dataclass
class IIDLILossConfig(USI3DLossConfig):
    """USI3D's weights and options plus IID-LI's LiDAR terms."""

    ic: float = 1.0
    dense: float = 1.0
    ic_normalize: bool = False
    lidar_gamma: float = 1.0
    holdout: float = 0.2
    dense_detach: bool = False

    def weights(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in IIDLIObjective.GENERATOR_TERMS}

    def validate(self) -> None:
        if not 0.0 < self.holdout < 1.0:
            raise ValueError(f"loss.holdout: must be in (0, 1), got {self.holdout}")
        if not self.lidar_gamma > 0:
            raise ValueError(f"loss.lidar_gamma must be > 0, got {self.lidar_gamma}")


class IIDLIObjective(USI3DObjective):
    """USI3D's objective on the 4-channel image domain, plus ``ic`` and ``dense``."""

    GENERATOR_TERMS = (*USI3DObjective.GENERATOR_TERMS, "ic", "dense")

    def __init__(self, cfg: IIDLILossConfig | None = None) -> None:
        cfg = cfg or IIDLILossConfig()
        cfg.validate()
        super().__init__(cfg)
        self.ic_loss = IntensityConsistencyLoss(normalize=cfg.ic_normalize,
                                                albedo_gamma=cfg.lidar_gamma)
        self.dense_loss = DensificationLoss()

    def image_input(self, model: IntrinsicModel, batch: dict[str, Any]) -> tuple[Tensor, Tensor, Terms]:
        image, lidar, mask = batch["image"], batch["lidar"], batch["mask"]
        if self.cfg.dense_detach:  # no graph through the module: only ``dense`` trains it
            with torch.no_grad():
                dense = model.densify(lidar, mask, image)
        else:
            dense = model.densify(lidar, mask, image)
        x_I01 = torch.cat([image, dense], 1)
        extra: Terms = {}
        if self.active("dense"):
            held = mask * (torch.rand_like(mask) < self.cfg.holdout).to(mask.dtype)
            kept = mask - held
            extra["dense"] = self.dense_loss(model.densify(lidar * kept, kept, image), lidar, held)
        return model.to_network(x_I01), x_I01, extra

    def _extra_generator_terms(self, model: IntrinsicModel, batch: dict[str, Any], terms: Terms,
                               albedo01: Tensor) -> None:
        if self.active("ic"):
            terms["ic"] = self.ic_loss(albedo01, batch["lidar"], batch["mask"])

    @torch.no_grad()
    def visuals(self, model: IntrinsicModel, batch: dict[str, Any]) -> tuple[Terms, Terms]:
        panels, masks = super().visuals(model, batch)
        panels["densified"] = model.densify(batch["lidar"], batch["mask"], batch["image"])
        panels["recon_I"] = panels["recon_I"][:, :3]
        return panels, masks
