"""USI3D's objective (Liu et al., CVPR 2020; docs/reference.md), reference bugs fixed.

Domains I (image), R (albedo), S (shade). With ``c_X, p_X = E_X(x_X)``,
``(p_RI, p_SI) = f_I(p_I)`` and random styles ``z_R ~ N(+m, I)``, ``z_S ~ N(-m, I)``
(``m = prior_mean = 10``), the generator makes

- within-domain reconstructions ``x_II = G_I(c_I, p_I)``, ``x_RR = G_R(c_R, p_R)``,
  ``x_SS = G_S(c_S, p_S)`` -- each domain with its **own** decoder (the reference swaps
  G_R and G_S there);
- translations ``x_RI = G_R(c_I, p_RI)``, ``x_SI = G_S(c_I, p_SI)``, with random styles
  ``x_RI~ = G_R(c_I, z_R)``, ``x_SI~ = G_S(c_I, z_S)``, and between the two intrinsic
  domains ``x_RS = G_R(c_S, z_R)``, ``x_SR = G_S(c_R, z_S)``.

Generator terms (``name``: IIW-config weight):

- ``adv`` (0.1): D_R on x_RS, x_RI, x_RI~; D_S on x_SR, x_SI, x_SI~.
- ``img`` (10): |x_II - x_I| + |x_RR - x_R| + |x_SS - x_S|.
- ``sty`` (0.1): each translation's re-encoded style against the code that made it --
  p_RI, p_SI, and the **random codes** z_R, z_S for x_RI~, x_SI~, x_RS, x_SR (the
  reference compares some of these with the wrong codes) -- plus
  |merger(p_RI, p_SI) - p_I| (USI3D's inverse mapping).
- ``cnt`` (0.1): re-encoded contents against c_I (x_RI, x_SI, x_RI~, x_SI~), c_S (x_RS)
  and c_R (x_SR).
- ``cyc`` (10): I->R->I and I->S->I, ``G_I(E^c(x), p_I)`` vs x_I for the mapped and the
  random translations; R->S->R ``G_R(E^c_S(x_SR), p_R)`` vs x_R and S->R->S
  ``G_S(E^c_R(x_RS), p_S)`` vs x_S. The re-encodings are those of ``sty``/``cnt``.
- ``phy`` (1): |x_I - x_RI * x_SI| + |x_I - x_RI~ * x_SI~| on [0, 1] values.
- ``kld`` (0.1): eq. 6 of LIET as written, ``mean |log softmax(p_RI) - log softmax(p_R)|``
  + the same for S, where **p_R = E^p_R(x_R) and p_S = E^p_S(x_S) are the style codes of
  the domain samples** of the batch (the synthetic albedo/shade). The random priors
  N(+-m, I) drive only the random-style terms above, with the same signs in the D and the
  G step (the reference flips them between the two). ``log_softmax`` keeps it finite (the
  reference's call is NaN on current PyTorch). Gradients reach both codes, as eq. 6 is
  written.
- ``smooth`` (1; 0 switches it off): multi-scale albedo smoothness of x_RI guided by the
  input image (the "**" configuration, on by default as in the original).

Discriminator (weighted by ``adv``): D_R scores x_R as real and x_RS, x_RI as fake; D_S
scores x_S as real and x_SR, x_SI as fake -- the fakes the reference's D step trains on
(the random-style image translations x_RI~, x_SI~ are fakes only in the G step). Each real
output is computed once and paired with every fake of its discriminator, which gives the
reference's loss and gradients (it scores the real once per fake) without its second
pass (eq. 4 repeats ``log D_R(x_R)`` likewise).
Every sum runs over the whole batch (the reference assumes batch 1 in places).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import torch
from torch import Tensor

from liet.losses import (
    AdversarialLoss,
    ContentReconstructionLoss,
    ImageReconstructionLoss,
    KLDLoss,
    PhysicalLoss,
    SmoothnessLoss,
    StyleReconstructionLoss,
)
from liet.models import IntrinsicModel

from .base import Objective, Terms, random_styles

__all__ = ["USI3DLossConfig", "USI3DObjective"]


@dataclass
class USI3DLossConfig:
    """Weights (by term name) and options of :class:`USI3DObjective` (IIW config)."""

    adv: float = 0.1
    img: float = 10.0
    sty: float = 0.1
    cnt: float = 0.1
    cyc: float = 10.0
    phy: float = 1.0
    kld: float = 0.1
    smooth: float = 1.0
    gan_mode: Literal["lsgan", "nsgan"] = "lsgan"
    kld_mode: Literal["l1_log", "kl"] = "l1_log"
    prior_mean: float = 10.0

    def weights(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in USI3DObjective.GENERATOR_TERMS}


class USI3DObjective(Objective):
    """USI3D's generator and discriminator losses (see the module docstring).

    Args:
        cfg: weights and options.
    """

    GENERATOR_TERMS = ("adv", "img", "sty", "cnt", "cyc", "phy", "kld", "smooth")

    def __init__(self, cfg: USI3DLossConfig | None = None) -> None:
        cfg = cfg or USI3DLossConfig()
        super().__init__(cfg.weights())
        self.cfg = cfg
        self.gan = AdversarialLoss(cfg.gan_mode)
        self.img_loss = ImageReconstructionLoss()
        self.sty_loss = StyleReconstructionLoss()
        self.cnt_loss = ContentReconstructionLoss()
        self.kld_loss = KLDLoss(cfg.kld_mode)
        self.phy_loss = PhysicalLoss()
        self.smooth_loss = SmoothnessLoss()

    # ----------------------------------------------------------------- inputs
    def image_input(self, model: IntrinsicModel, batch: dict[str, Any]) -> tuple[Tensor, Tensor, Terms]:
        """``(x_I network input, x_I in [0, 1], extra terms)`` of domain I."""
        return model.prepare_image(batch["image"]), batch["image"], {}

    def _domain_inputs(self, model: IntrinsicModel, batch: dict[str, Any]) -> tuple[Tensor, Tensor]:
        return model.to_network(batch["domain_albedo"]), model.to_network(batch["domain_shade"])

    # ----------------------------------------------------------------- discriminator
    def discriminator_terms(self, model: IntrinsicModel, batch: dict[str, Any]) -> Terms:
        x_R, x_S = self._domain_inputs(model, batch)
        with torch.no_grad():
            c_I, p_I = model.encode("I", model.prepare_image(
                batch["image"], batch.get("lidar"), batch.get("mask")))
            codes = model.map_style("I", p_I)
            z_R = random_styles(p_I, self.cfg.prior_mean).to(p_I.dtype)
            z_S = random_styles(p_I, -self.cfg.prior_mean).to(p_I.dtype)
            fakes_R = [model.decode("R", c_I, codes["R"]),
                       model.decode("R", model.encode_content("S", x_S), z_R)]
            fakes_S = [model.decode("S", c_I, codes["S"]),
                       model.decode("S", model.encode_content("R", x_R), z_S)]
        real_R, out_RI, out_RS = model.discriminate_many("R", [x_R, *fakes_R])
        real_S, out_SI, out_SR = model.discriminate_many("S", [x_S, *fakes_S])
        d = self.gan.discriminator
        parts = {"RI": d(out_RI, real_R), "RS": d(out_RS, real_R),
                 "SI": d(out_SI, real_S), "SR": d(out_SR, real_S)}
        self._keep_adversarial_parts("d", parts, self.gan.undecided(real_R))
        return {"adv": (parts["RI"] + parts["RS"]) + (parts["SI"] + parts["SR"])}

    # ----------------------------------------------------------------- generator
    def generator_terms(self, model: IntrinsicModel, batch: dict[str, Any]) -> Terms:
        x_I, image01, extra = self.image_input(model, batch)
        x_R, x_S = self._domain_inputs(model, batch)
        albedo01, shade01 = batch["domain_albedo"], batch["domain_shade"]
        rgb01 = batch["image"]
        to01 = model.from_network

        c_I, p_I = model.encode("I", x_I)
        c_R, p_R = model.encode("R", x_R)
        c_S, p_S = model.encode("S", x_S)
        codes = model.map_style("I", p_I)
        p_RI, p_SI = codes["R"], codes["S"]
        z_R = random_styles(p_I, self.cfg.prior_mean).to(p_I.dtype)
        z_S = random_styles(p_I, -self.cfg.prior_mean).to(p_I.dtype)

        x_RI = model.decode("R", c_I, p_RI)
        x_SI = model.decode("S", c_I, p_SI)
        x_RIz = model.decode("R", c_I, z_R)
        x_SIz = model.decode("S", c_I, z_S)
        x_RS = model.decode("R", c_S, z_R)
        x_SR = model.decode("S", c_R, z_S)

        # re-encodings, each once; shared by sty, cnt and cyc
        c_RI, s_RI = model.encode("R", x_RI)
        c_SI, s_SI = model.encode("S", x_SI)
        c_RIz, s_RIz = model.encode("R", x_RIz)
        c_SIz, s_SIz = model.encode("S", x_SIz)
        c_RS, s_RS = model.encode("R", x_RS)
        c_SR, s_SR = model.encode("S", x_SR)

        terms: Terms = dict(extra)
        if self.active("adv"):
            g = self.gan.generator
            out_RS, out_RI, out_RIz = model.discriminate_many("R", [x_RS, x_RI, x_RIz])
            out_SR, out_SI, out_SIz = model.discriminate_many("S", [x_SR, x_SI, x_SIz])
            parts = {"RS": g(out_RS), "RI": g(out_RI), "RIz": g(out_RIz),
                     "SR": g(out_SR), "SI": g(out_SI), "SIz": g(out_SIz)}
            self._keep_adversarial_parts("g", parts)
            terms["adv"] = sum(parts.values())  # type: ignore[assignment]
        if self.active("img"):
            terms["img"] = self.img_loss([
                (to01(model.decode("I", c_I, p_I)), image01),
                (to01(model.decode("R", c_R, p_R)), albedo01),
                (to01(model.decode("S", c_S, p_S)), shade01),
            ])
        if self.active("sty"):
            terms["sty"] = self.sty_loss([
                (s_RI, p_RI), (s_SI, p_SI), (s_RIz, z_R), (s_SIz, z_S), (s_RS, z_R), (s_SR, z_S),
                (model.merge_style(p_RI, p_SI), p_I),
            ])
        if self.active("cnt"):
            terms["cnt"] = self.cnt_loss([
                (c_RI, c_I), (c_SI, c_I), (c_RIz, c_I), (c_SIz, c_I), (c_RS, c_S), (c_SR, c_R),
            ])
        if self.active("cyc"):
            terms["cyc"] = self.img_loss([
                (to01(model.decode("I", c_RI, p_I)), image01),
                (to01(model.decode("I", c_SI, p_I)), image01),
                (to01(model.decode("I", c_RIz, p_I)), image01),
                (to01(model.decode("I", c_SIz, p_I)), image01),
                (to01(model.decode("R", c_SR, p_R)), albedo01),
                (to01(model.decode("S", c_RS, p_S)), shade01),
            ])
        if self.active("phy"):
            terms["phy"] = (self.phy_loss(rgb01, to01(x_RI), to01(x_SI))
                            + self.phy_loss(rgb01, to01(x_RIz), to01(x_SIz)))
        if self.active("kld"):
            terms["kld"] = self.kld_loss([(p_RI, p_R), (p_SI, p_S)])
        if self.active("smooth"):
            terms["smooth"] = self.smooth_loss(to01(x_RI), rgb01)
        self._extra_generator_terms(model, batch, terms, to01(x_RI))
        return terms

    def _extra_generator_terms(self, model: IntrinsicModel, batch: dict[str, Any], terms: Terms,
                               albedo01: Tensor) -> None:
        """Hook for methods built on USI3D's objective (IID-LI adds its LiDAR terms)."""

    # ----------------------------------------------------------------- visuals
    @torch.no_grad()
    def visuals(self, model: IntrinsicModel, batch: dict[str, Any]) -> tuple[Terms, Terms]:
        x_I = model.prepare_image(batch["image"], batch.get("lidar"), batch.get("mask"))
        x_R, x_S = self._domain_inputs(model, batch)
        c_I, p_I = model.encode("I", x_I)
        codes = model.map_style("I", p_I)
        c_R, p_R = model.encode("R", x_R)
        c_S, p_S = model.encode("S", x_S)
        to01 = model.from_network
        panels = {
            "input": batch["image"],
            "albedo": to01(model.decode("R", c_I, codes["R"])),
            "shade": to01(model.decode("S", c_I, codes["S"])),
            "lidar": batch["lidar"],
            "recon_I": to01(model.decode("I", c_I, p_I)),
            "x_R": batch["domain_albedo"],
            "recon_R": to01(model.decode("R", c_R, p_R)),
            "x_S": batch["domain_shade"],
            "recon_S": to01(model.decode("S", c_S, p_S)),
        }
        return panels, {"lidar": batch["mask"]}
