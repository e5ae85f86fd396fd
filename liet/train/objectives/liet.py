"""LIET's objective: eqs. 1-9 of the LIET paper (docs/reference.md).

Domains I (image), L (LiDAR intensity), R (albedo), S (shade). Encodings, each computed
once: ``c_X, p_X = E_X(x_X)`` for X in I, L, R, S; style mappings
``(p_RI, p_SI, p_LI) = f_I(p_I)`` and ``(p_RL, p_SL, p_IL) = f_L(p_L)``.

- Image-encoder path: ``x_RI = G_R(c_I, p_RI)``, ``x_SI = G_S(c_I, p_SI)``,
  ``x_LI = G_L(c_I, p_LI)``.
- LiDAR-encoder path: ``x_RL = G_R(c_L, p_RL)``, ``x_SL = G_S(c_L, p_SL)``,
  ``x_IL = G_I(c_L, p_IL)``.
- x_LI and x_IL are the image-LiDAR conversion (ILC) paths; ``ilc=false`` removes them
  and all their terms (D_L and D_I are then unused), Table 4's "w/o ILC".

Generator terms (eq. 9 weights):

- ``adv`` (1, eq. 4): D_R(x_RI), D_R(x_RL), D_S(x_SI), D_S(x_SL), D_L(x_LI), D_I(x_IL).
- ``img`` (100, eq. 1): |x_II - x_I| + |x_LL - x_L| + |x_RR - x_R| + |x_SS - x_S|.
- ``sty`` (10, eq. 2) and ``cnt`` (1, eq. 3): re-encoded styles of x_LI, x_RI, x_SI,
  x_IL, x_RL, x_SL against p_LI, p_RI, p_SI, p_IL, p_RL, p_SL; re-encoded contents of
  the image path against c_I, of the LiDAR path against c_L (one encoder pass each).
- ``kld`` (1, eq. 6): ``|log q(p_RI) - log q(p_R)| + |log q(p_SI) - log q(p_S)|`` with
  ``q = softmax`` over style channels and **p_R = E^p_R(x_R), p_S = E^p_S(x_S), the style
  codes of the batch's albedo and shade domain samples**: eq. 6 aligns the styles
  inferred from the image with those "calculated from synthetic data". (USI3D's random
  N(+-10, I) priors belong to its random-style terms, which LIET does not have.)
  Gradients reach both codes, as eq. 6 is written.
- ``vgg`` (1, eq. 5): VGG-19 perceptual distance of x_RI to x_I, on [0, 1] values; the
  features of x_I are computed once, without gradient.
- ``phy`` (10, eq. 7): |x_I - x_RI * x_SI| on [0, 1] values.
- ``aa`` (100, eq. 8): albedo alignment of gray(x_RI) to stop-gradient gray(x_RL) on the
  LiDAR mask, instance-normalised; ``instance_norm`` and ``grayscale`` switch the two
  steps off (Table 4); ``aa=0`` removes the term.
- ``smooth`` (0 = off; Table 3's "**" variant uses 1): USI3D's albedo smoothness on x_RI.
- ``anchor`` (0 = off, the paper): anchors the LiDAR-encoder path to its input, an
  intensity-consistency distance between gray(x_RL) and the LiDAR intensity x_L on the
  observed points (instance-normalised over the points with ``anchor_normalize``, the
  default). Its gradient reaches the LiDAR path only (E_L, f_L and G_R through x_RL), never
  the image encoders. Eqs. 1-9 leave x_RL's polarity free: the GAN terms only ask it to look
  like an albedo, so without this term x_RL may learn an inverted intensity-to-albedo
  mapping, which L_AA then copies into x_RI (docs/lidar_path.md).

L_AA's form, ``aa_mode``: ``eq8`` (the paper: instance-normalised maps on the LiDAR points,
statistics over the whole masked map or, with ``aa_masked_statistics``, over the points), or
the local forms of :class:`liet.losses.LocalAlbedoAlignmentLoss` on the log-ratios between
points at most ``aa_radius`` pixels apart: ``ratio`` (match x_RL's local contrasts) and
``flat`` (flat where x_RL is flat, within ``aa_sigma`` in log; material edges left alone).

``lidar_gamma`` (1 = the paper: as stored): albedos are raised to this power, i.e. decoded
from the images' encoding to linear light, before the anchor and L_AA compare them with the
LiDAR or with each other; a LiDAR measures *linear* reflectance, while images and albedos are
stored gamma-encoded (2.2 for the embedded data and close to it for sRGB photos), so an
affine alignment of stored values bends every ratio by that power.

L_AA's schedule: ``aa_start`` (iterations with the term off) and ``aa_ramp`` (iterations of a
linear ramp of its weight to ``aa`` afterwards); 0 and 0 (the paper) apply it fully from the
first step, before the LiDAR path it aligns to has learned anything.

LiDAR maps are sparse: missing pixels hold no measurement (docs/data.md). With
``mask_lidar`` (default) every L-domain term takes the mask: the L reconstruction is a
masked L1 over the observed points, and generated LiDAR maps x_LI are masked with the
batch's mask (missing pixels set to 0 intensity, as in the real maps) before D_L scores
them and before they are re-encoded. ``mask_lidar=false`` treats the sparse map as a
dense image, as eq. 1 is literally written.

Discriminator (weighted by ``adv``): D_R: x_R real vs x_RI, x_RL fake; D_S: x_S vs x_SI,
x_SL; D_L: x_L vs x_LI; D_I: x_I vs x_IL (each real output computed once).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import kornia
import torch
from torch import Tensor, nn

from liet.eval.lidar_path import rank_correlation
from liet.losses import (
    AdversarialLoss,
    AlbedoAlignmentLoss,
    ContentReconstructionLoss,
    ImageReconstructionLoss,
    IntensityConsistencyLoss,
    KLDLoss,
    LocalAlbedoAlignmentLoss,
    MaskedL1Loss,
    PerceptualLoss,
    PhysicalLoss,
    SmoothnessLoss,
    StyleReconstructionLoss,
)
from liet.losses._utils import decode_gamma
from liet.losses.perceptual import WEIGHTS_ENV_VAR
from liet.models import IntrinsicModel

from .base import Objective, Terms

__all__ = ["LIETLossConfig", "LIETObjective", "VGGWeightsError", "check_vgg_weights"]


class VGGWeightsError(FileNotFoundError):
    """The VGG perceptual loss is on with pretrained weights, but no weights file is there."""


@dataclass
class LIETLossConfig:
    """Weights (by term name, eq. 9) and the ablation switches of Tables 3 and 4."""

    adv: float = 1.0
    img: float = 100.0
    sty: float = 10.0
    cnt: float = 1.0
    kld: float = 1.0
    vgg: float = 1.0
    phy: float = 10.0
    aa: float = 100.0
    smooth: float = 0.0
    anchor: float = 0.0
    ilc: bool = True
    instance_norm: bool = True
    grayscale: bool = True
    aa_masked_statistics: bool = False
    aa_mode: Literal["eq8", "ratio", "flat"] = "eq8"
    aa_radius: int = 3
    aa_sigma: float = 0.1
    aa_start: int = 0
    aa_ramp: int = 0
    anchor_normalize: bool = True
    lidar_gamma: float = 1.0
    mask_lidar: bool = True
    gan_mode: Literal["lsgan", "nsgan"] = "lsgan"
    kld_mode: Literal["l1_log", "kl"] = "l1_log"
    vgg_pretrained: bool = True
    vgg_weights: str | None = None

    def weights(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in LIETObjective.GENERATOR_TERMS}

    def validate(self) -> None:
        if self.aa_radius < 1 or not self.aa_sigma > 0:
            raise ValueError(f"loss.aa_radius must be >= 1 and loss.aa_sigma > 0, got "
                             f"{self.aa_radius} and {self.aa_sigma}")
        if not self.lidar_gamma > 0:
            raise ValueError(f"loss.lidar_gamma must be > 0, got {self.lidar_gamma}")
        if self.aa_start < 0 or self.aa_ramp < 0:
            raise ValueError(f"loss.aa_start and loss.aa_ramp must be >= 0, got "
                             f"{self.aa_start} and {self.aa_ramp}")

    def aa_factor(self, step: int) -> float:
        """L_AA's schedule: 0 before ``aa_start``, then a linear ramp to 1 over ``aa_ramp``
        iterations (``step`` counts from 0; the paper: 1 from the start)."""
        if step < self.aa_start:
            return 0.0
        if self.aa_ramp == 0:
            return 1.0
        return min(1.0, (step - self.aa_start + 1) / self.aa_ramp)


def check_vgg_weights(cfg: LIETLossConfig) -> Path | None:
    """The VGG-19 weights file the config needs (``None`` if none); fail early if missing.

    ``loss.vgg_weights`` unset falls back to ``$LIET_VGG19_WEIGHTS`` (as ``PerceptualLoss``).

    Raises:
        VGGWeightsError: ``loss.vgg`` > 0 with ``loss.vgg_pretrained=true`` and no
            ``loss.vgg_weights`` file.
    """
    if cfg.vgg == 0 or not cfg.vgg_pretrained:
        return None
    given = cfg.vgg_weights or os.environ.get(WEIGHTS_ENV_VAR) or None
    hint = (
        "The VGG perceptual loss (loss.vgg, LIET eq. 5) needs ImageNet-pretrained VGG-19 "
        "weights, which cannot be downloaded here. Give their file with "
        "loss.vgg_weights=/path/to/vgg19.pth (torchvision's vgg19 state dict, .pth or "
        ".safetensors), or set loss.vgg_pretrained=false (a random VGG: not the paper's "
        "setting) or loss.vgg=0 (no VGG term)."
    )
    if given is None:
        raise VGGWeightsError(f"loss.vgg_weights is not set (nor ${WEIGHTS_ENV_VAR}). {hint}")
    path = Path(given).expanduser()
    if not path.is_file():
        raise VGGWeightsError(f"loss.vgg_weights={given}: no such file. {hint}")
    return path


class LIETObjective(Objective):
    """LIET's generator and discriminator losses (see the module docstring).

    Args:
        cfg: weights and switches.
    """

    GENERATOR_TERMS = ("adv", "img", "sty", "cnt", "kld", "vgg", "phy", "aa", "smooth", "anchor")

    def __init__(self, cfg: LIETLossConfig | None = None) -> None:
        cfg = cfg or LIETLossConfig()
        super().__init__(cfg.weights())
        self.cfg = cfg
        self.gan = AdversarialLoss(cfg.gan_mode)
        self.img_loss = ImageReconstructionLoss()
        self.masked_l1 = MaskedL1Loss()  # the L reconstruction on the observed points
        self.sty_loss = StyleReconstructionLoss()
        self.cnt_loss = ContentReconstructionLoss()
        self.kld_loss = KLDLoss(cfg.kld_mode)
        self.phy_loss = PhysicalLoss()
        self.aa_loss: nn.Module
        if cfg.aa_mode == "eq8":
            self.aa_loss = AlbedoAlignmentLoss(instance_norm=cfg.instance_norm,
                                               grayscale=cfg.grayscale,
                                               masked_statistics=cfg.aa_masked_statistics)
        else:
            self.aa_loss = LocalAlbedoAlignmentLoss(mode=cfg.aa_mode, radius=cfg.aa_radius,
                                                    sigma=cfg.aa_sigma, grayscale=cfg.grayscale)
        self.smooth_loss = SmoothnessLoss()
        self.anchor_loss = IntensityConsistencyLoss(normalize=cfg.anchor_normalize)
        self.vgg_loss: PerceptualLoss | None = None
        if self.active("vgg"):
            weights = check_vgg_weights(cfg)
            self.vgg_loss = PerceptualLoss(pretrained=cfg.vgg_pretrained,
                                           weights=None if weights is None else str(weights))

    # ----------------------------------------------------------------- helpers
    def _mask_lidar(self, model: IntrinsicModel, y: Tensor, mask: Tensor) -> Tensor:
        """A generated LiDAR map with its missing pixels set to 0 intensity (network space)."""
        if not self.cfg.mask_lidar:
            return y
        return model.to_network(model.from_network(y) * mask)

    def _inputs(self, model: IntrinsicModel, batch: dict[str, Any]) -> tuple[Tensor, ...]:
        x_I = model.prepare_image(batch["image"])
        x_L = model.to_network(batch["lidar"])
        x_R = model.to_network(batch["domain_albedo"])
        x_S = model.to_network(batch["domain_shade"])
        return x_I, x_L, x_R, x_S

    # ----------------------------------------------------------------- discriminator
    def discriminator_terms(self, model: IntrinsicModel, batch: dict[str, Any]) -> Terms:
        x_I, x_L, x_R, x_S = self._inputs(model, batch)
        ilc = self.cfg.ilc
        with torch.no_grad():
            c_I, p_I = model.encode("I", x_I)
            c_L, p_L = model.encode("L", x_L)
            cI, cL = model.map_style("I", p_I), model.map_style("L", p_L)
            fakes = {
                "R": [model.decode("R", c_I, cI["R"]), model.decode("R", c_L, cL["R"])],
                "S": [model.decode("S", c_I, cI["S"]), model.decode("S", c_L, cL["S"])],
            }
            if ilc:
                fakes["L"] = [self._mask_lidar(model, model.decode("L", c_I, cI["L"]),
                                               batch["mask"])]
                fakes["I"] = [model.decode("I", c_L, cL["I"])]
        sources = {"R": "IL", "S": "IL", "L": "I", "I": "L"}  # the fakes' sources, in order
        reals = {"R": x_R, "S": x_S, "L": x_L, "I": x_I}
        parts: Terms = {}
        for d, fs in fakes.items():
            real_out, *fake_outs = model.discriminate_many(d, [reals[d], *fs])
            for source, fake_out in zip(sources[d], fake_outs):
                parts[d + source] = self.gan.discriminator(fake_out, real_out)
        self._keep_adversarial_parts("d", parts, self.gan.undecided(real_out))
        return {"adv": sum(parts.values())}  # type: ignore[dict-item]

    # ----------------------------------------------------------------- generator
    def generator_terms(self, model: IntrinsicModel, batch: dict[str, Any]) -> Terms:
        x_I, x_L, x_R, x_S = self._inputs(model, batch)
        image01, lidar01, mask = batch["image"], batch["lidar"], batch["mask"]
        albedo01, shade01 = batch["domain_albedo"], batch["domain_shade"]
        to01 = model.from_network
        ilc = self.cfg.ilc

        c_I, p_I = model.encode("I", x_I)
        c_L, p_L = model.encode("L", x_L)
        c_R, p_R = model.encode("R", x_R)
        c_S, p_S = model.encode("S", x_S)
        cI, cL = model.map_style("I", p_I), model.map_style("L", p_L)

        x_RI = model.decode("R", c_I, cI["R"])
        x_SI = model.decode("S", c_I, cI["S"])
        x_RL = model.decode("R", c_L, cL["R"])
        x_SL = model.decode("S", c_L, cL["S"])
        # translation -> (domain, target style, source content); re-encoded once each
        translations = {
            "RI": ("R", x_RI, cI["R"], c_I), "SI": ("S", x_SI, cI["S"], c_I),
            "RL": ("R", x_RL, cL["R"], c_L), "SL": ("S", x_SL, cL["S"], c_L),
        }
        if ilc:
            x_LI = self._mask_lidar(model, model.decode("L", c_I, cI["L"]), mask)
            x_IL = model.decode("I", c_L, cL["I"])
            translations["LI"] = ("L", x_LI, cI["L"], c_I)
            translations["IL"] = ("I", x_IL, cL["I"], c_L)

        terms: Terms = {}
        if self.active("sty") or self.active("cnt"):
            recoded = {k: model.encode(d, x) for k, (d, x, _, _) in translations.items()}
            if self.active("sty"):
                terms["sty"] = self.sty_loss(
                    [(recoded[k][1], p) for k, (_, _, p, _) in translations.items()])
            if self.active("cnt"):
                terms["cnt"] = self.cnt_loss(
                    [(recoded[k][0], c) for k, (_, _, _, c) in translations.items()])
        if self.active("adv"):
            by_domain: dict[str, dict[str, Tensor]] = {}
            for name, (d, x, _, _) in translations.items():
                by_domain.setdefault(d, {})[name] = x
            parts = {name: self.gan.generator(out) for d, xs in by_domain.items()
                     for name, out in zip(xs, model.discriminate_many(d, list(xs.values())))}
            self._keep_adversarial_parts("g", parts)
            terms["adv"] = sum(parts.values())  # type: ignore[assignment]
        if self.active("img"):
            x_LL = to01(model.decode("L", c_L, p_L))
            pairs = [(to01(model.decode("I", c_I, p_I)), image01),
                     (to01(model.decode("R", c_R, p_R)), albedo01),
                     (to01(model.decode("S", c_S, p_S)), shade01)]
            if self.cfg.mask_lidar:
                terms["img"] = self.img_loss(pairs) + self.masked_l1(x_LL, lidar01, mask)
            else:
                terms["img"] = self.img_loss([*pairs, (x_LL, lidar01)])
        if self.active("kld"):
            terms["kld"] = self.kld_loss([(cI["R"], p_R), (cI["S"], p_S)])
        albedo_I = to01(x_RI)
        if self.active("vgg"):
            assert self.vgg_loss is not None
            terms["vgg"] = self.vgg_loss(albedo_I, image01)
        if self.active("phy"):
            terms["phy"] = self.phy_loss(image01, albedo_I, to01(x_SI))
        if self.active("aa"):
            terms["aa"] = self.aa_loss(self._linear(albedo_I), self._linear(to01(x_RL)).detach(),
                                       mask)
        if self.active("smooth"):
            terms["smooth"] = self.smooth_loss(albedo_I, image01)
        if self.active("anchor"):
            terms["anchor"] = self.anchor_loss(self._linear(to01(x_RL)), lidar01, mask)
        self._last_lidar_path = (to01(x_RL).detach(), lidar01, mask)
        return terms

    def _linear(self, albedo: Tensor) -> Tensor:
        """An albedo in [0, 1] decoded to linear light (``albedo ** lidar_gamma``) for the
        comparisons with the LiDAR, which measures linear reflectance; as is for gamma 1."""
        return decode_gamma(albedo, self.cfg.lidar_gamma)

    def step_diagnostics(self) -> dict[str, float]:
        """The adversarial parts (:meth:`Objective.step_diagnostics`) and ``rank_corr``: the
        rank correlation of gray x_RL with the LiDAR intensity on the observed points of the
        last generator step's batch (mean over its samples); < 0 is an inverted LiDAR path
        (:mod:`liet.eval.lidar_path`)."""
        figures = super().step_diagnostics()
        last = getattr(self, "_last_lidar_path", None)
        if last is None:
            return figures
        x_rl, lidar, mask = last
        gray = kornia.color.rgb_to_grayscale(x_rl.float())
        corr = [rank_correlation(g[0], lid[0], m[0]) for g, lid, m in zip(gray, lidar, mask)]
        corr = [c for c in corr if c == c]
        if corr:
            figures["rank_corr"] = sum(corr) / len(corr)
        return figures

    def weight_factor(self, term: str, step: int) -> float:
        return self.cfg.aa_factor(step) if term == "aa" else 1.0

    # ----------------------------------------------------------------- visuals
    @torch.no_grad()
    def visuals(self, model: IntrinsicModel, batch: dict[str, Any]) -> tuple[Terms, Terms]:
        x_I, x_L, _, _ = self._inputs(model, batch)
        c_I, p_I = model.encode("I", x_I)
        c_L, p_L = model.encode("L", x_L)
        cI, cL = model.map_style("I", p_I), model.map_style("L", p_L)
        to01 = model.from_network
        mask = batch["mask"]
        panels = {
            "input": batch["image"],
            "albedo": to01(model.decode("R", c_I, cI["R"])),
            "shade": to01(model.decode("S", c_I, cI["S"])),
            "lidar": batch["lidar"],
            "albedo_L": to01(model.decode("R", c_L, cL["R"])),
            "shade_L": to01(model.decode("S", c_L, cL["S"])),
            "recon_I": to01(model.decode("I", c_I, p_I)),
            "recon_L": to01(model.decode("L", c_L, p_L)),
            "lidar_I": to01(model.decode("L", c_I, cI["L"])),
            "image_L": to01(model.decode("I", c_L, cL["I"])),
        }
        return panels, {"lidar": mask, "recon_L": mask, "lidar_I": mask}
