"""Stand-in training objectives, built on the public model API only.

The benchmark times the training engineer's real objective (``liet.train.objectives``)
whenever it can import and build it; these proxies exist so the benchmark runs before
that code lands and to cross-check its work (FLOPs). They follow REFERENCE.md sec. 4
(USI3D with the listed bug fixes), sec. 6 (LIET, eqs. 1-8) and sec. 7 (IID-LI); they
are not used for training anything.

One :meth:`ProxyObjective.step` is one discriminator update (fakes made under
``no_grad``, each real scored once) followed by one generator update, with Adam
(lr 1e-4, betas (0.5, 0.999), L2 1e-4) on both sides.
"""

from __future__ import annotations

import contextlib

import torch
from torch import Tensor

from liet.losses import functional as LF

__all__ = ["ProxyObjective"]

_L1 = lambda a, b: (a - b).abs().mean()  # noqa: E731


def _gan_g(outs: list[Tensor]) -> Tensor:
    return LF.adversarial_generator_loss(outs)


def _gan_d(fake: list[Tensor], real: list[Tensor]) -> Tensor:
    return LF.adversarial_discriminator_loss(fake, real)


class ProxyObjective:
    """USI3D / IID-LI / LIET D + G step on the model API (see the module docstring).

    Args:
        model: ``liet.create_model(recipe)``.
        precision: ``"fp32"`` or ``"bf16"`` (CPU/CUDA autocast of the forward passes).
        channels_last: convert the model and every input to channels-last.
        vgg: LIET only: a ``liet.losses.PerceptualLoss`` (random weights in the benchmark).
    """

    def __init__(self, model, precision: str = "fp32", channels_last: bool = False, vgg=None):
        self.model = model
        self.name = model.config["name"]
        self.precision = precision
        self.channels_last = channels_last
        self.vgg = vgg
        dev = next(model.parameters()).device
        self.device = dev
        if channels_last:
            model.to(memory_format=torch.channels_last)
        kw = dict(lr=1e-4, betas=(0.5, 0.999), weight_decay=1e-4)
        self.opt_g = torch.optim.Adam(list(model.generator_parameters()), **kw)
        self.opt_d = torch.optim.Adam(list(model.discriminator_parameters()), **kw)
        self.style_dim = model.config["style_dim"]

    # ------------------------------------------------------------------ helpers
    def _autocast(self):
        if self.precision == "bf16":
            return torch.autocast(self.device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def _prior(self, b: int, sign: float) -> Tensor:
        return torch.randn(b, self.style_dim, 1, 1, device=self.device) + sign * 10.0

    def _inputs(self, batch):
        m = self.model
        cl = torch.channels_last if self.channels_last else torch.contiguous_format
        get = lambda k: batch[k].to(self.device).contiguous(memory_format=cl)  # noqa: E731
        image, lidar, mask = get("image"), get("lidar"), get("mask")
        x = {
            "R": m.to_network(get("domain_albedo")),
            "S": m.to_network(get("domain_shade")),
        }
        if self.name == "liet":
            x["L"] = m.to_network(lidar)
        return image, lidar, mask, x

    def _set_requires_grad(self, params, flag: bool) -> None:
        for p in params:
            p.requires_grad_(flag)

    # ------------------------------------------------------------------ step
    def step(self, batch) -> dict[str, float]:
        image, lidar, mask, x = self._inputs(batch)
        d_loss = self._d_step(image, lidar, mask, x)
        g_loss = self._g_step(image, lidar, mask, x)
        return {"loss_d": float(d_loss), "loss_g": float(g_loss)}

    def _fakes_for_d(self, image, lidar, mask, x):
        """(domain, fake) pairs scored by the discriminators; computed without a graph."""
        m = self.model
        b = image.shape[0]
        xi = m.prepare_image(image, lidar, mask)
        if self.name == "liet":
            c_i, p_i = m.encode("I", xi)
            c_l, p_l = m.encode("L", x["L"])
            f_i, f_l = m.map_style("I", p_i), m.map_style("L", p_l)
            return [("R", m.decode("R", c_i, f_i["R"])), ("S", m.decode("S", c_i, f_i["S"])),
                    ("L", m.decode("L", c_i, f_i["L"])), ("R", m.decode("R", c_l, f_l["R"])),
                    ("S", m.decode("S", c_l, f_l["S"])), ("I", m.decode("I", c_l, f_l["I"]))], xi
        c_i, p_i = m.encode("I", xi)
        c_r = m.encode_content("R", x["R"])
        c_s = m.encode_content("S", x["S"])
        codes = m.map_style("I", p_i)
        p_r, p_s = self._prior(b, +1), self._prior(b, -1)
        return [("R", m.decode("R", c_s, p_r)), ("R", m.decode("R", c_i, codes["R"])),
                ("S", m.decode("S", c_r, p_s)), ("S", m.decode("S", c_i, codes["S"]))], xi

    def _d_step(self, image, lidar, mask, x):
        m = self.model
        self.opt_d.zero_grad(set_to_none=True)
        with self._autocast():
            with torch.no_grad():
                fakes, xi = self._fakes_for_d(image, lidar, mask, x)
            reals = dict(x, I=xi)
            real_out = {d: m.discriminate(d, reals[d]) for d in {d for d, _ in fakes}}
            loss = 0.0
            for d, f in fakes:
                loss = loss + _gan_d(m.discriminate(d, f), real_out[d])
        loss.backward()
        self.opt_d.step()
        return loss.detach()

    def _g_step(self, image, lidar, mask, x):
        m = self.model
        self.opt_g.zero_grad(set_to_none=True)
        dparams = list(m.discriminator_parameters())
        self._set_requires_grad(dparams, False)
        try:
            with self._autocast():
                if self.name == "liet":
                    loss = self._g_liet(image, lidar, mask, x)
                else:
                    loss = self._g_usi3d(image, lidar, mask, x)
            loss.backward()
        finally:
            self._set_requires_grad(dparams, True)
        self.opt_g.step()
        return loss.detach()

    def _g_usi3d(self, image, lidar, mask, x):
        """USI3D's generator terms (REFERENCE.md sec. 4) with the bug fixes; IID-LI adds
        densification, intensity consistency and the smoothness term."""
        m = self.model
        b = image.shape[0]
        xi = m.prepare_image(image, lidar, mask)
        x_r, x_s = x["R"], x["S"]
        c_i, p_i = m.encode("I", xi)
        c_r, p_r_enc = m.encode("R", x_r)
        c_s, p_s_enc = m.encode("S", x_s)
        codes = m.map_style("I", p_i)
        p_ri, p_si = codes["R"], codes["S"]
        p_i_merged = m.merge_style(p_ri, p_si)
        p_r, p_s = self._prior(b, +1), self._prior(b, -1)
        # within-domain reconstructions (each with its own decoder)
        rec_i = m.decode("I", c_i, p_i)
        rec_r = m.decode("R", c_r, p_r_enc)
        rec_s = m.decode("S", c_s, p_s_enc)
        # cross-domain
        x_rs = m.decode("R", c_s, p_r)
        x_ri = m.decode("R", c_i, p_ri)
        x_ri_rand = m.decode("R", c_i, p_r)
        x_sr = m.decode("S", c_r, p_s)
        x_si = m.decode("S", c_i, p_si)
        x_si_rand = m.decode("S", c_i, p_s)
        # re-encode
        c_rs, p_rs = m.encode("R", x_rs)
        c_ri, p_ri_rec = m.encode("R", x_ri)
        c_ri_rand, p_ri_rand = m.encode("R", x_ri_rand)
        c_sr, p_sr = m.encode("S", x_sr)
        c_si, p_si_rec = m.encode("S", x_si)
        c_si_rand, p_si_rand = m.encode("S", x_si_rand)
        # cycles
        cyc = [
            (m.decode("R", c_sr, p_r_enc), x_r),
            (m.decode("I", c_ri, p_i), xi),
            (m.decode("I", c_ri_rand, p_i), xi),
            (m.decode("S", c_rs, p_s_enc), x_s),
            (m.decode("I", c_si, p_i), xi),
            (m.decode("I", c_si_rand, p_i), xi),
        ]
        loss = 10 * (_L1(rec_i, xi) + _L1(rec_r, x_r) + _L1(rec_s, x_s))
        loss = loss + 0.1 * (
            _L1(p_i_merged, p_i) + _L1(p_ri_rec, p_ri) + _L1(p_ri_rand, p_r) + _L1(p_rs, p_r)
            + _L1(p_sr, p_s) + _L1(p_si_rec, p_si) + _L1(p_si_rand, p_s)
        )
        loss = loss + 0.1 * (
            _L1(c_rs, c_s) + _L1(c_ri, c_i) + _L1(c_ri_rand, c_i) + _L1(c_sr, c_r)
            + _L1(c_si, c_i) + _L1(c_si_rand, c_i)
        )
        loss = loss + 10 * sum(_L1(a, t) for a, t in cyc)
        loss = loss + 0.1 * (
            _gan_g(m.discriminate("R", x_rs)) + _gan_g(m.discriminate("R", x_ri))
            + _gan_g(m.discriminate("R", x_ri_rand)) + _gan_g(m.discriminate("S", x_sr))
            + _gan_g(m.discriminate("S", x_si)) + _gan_g(m.discriminate("S", x_si_rand))
        )
        a, a_rand = m.from_network(x_ri), m.from_network(x_ri_rand)
        s, s_rand = m.from_network(x_si), m.from_network(x_si_rand)
        loss = loss + LF.physical_loss(image, a, s) + LF.physical_loss(image, a_rand, s_rand)
        loss = loss + 0.1 * LF.kld_loss([(p_ri, p_r_enc), (p_si, p_s_enc)])
        loss = loss + LF.smoothness_loss(a.float(), image) + LF.smoothness_loss(a_rand.float(), image)
        if self.name == "iid_li":
            loss = loss + LF.intensity_consistency_loss(a.float(), lidar, mask)
            hide = (torch.rand_like(mask) < 0.5).to(mask.dtype) * mask
            pred = m.densifier(lidar, mask - hide, image)
            loss = loss + LF.densification_loss(pred.float(), lidar, hide)
        return loss

    def _g_liet(self, image, lidar, mask, x):
        """LIET's generator terms (REFERENCE.md sec. 6, eq. 9 weights)."""
        m = self.model
        xi, xl, x_r, x_s = m.prepare_image(image), x["L"], x["R"], x["S"]
        c_i, p_i = m.encode("I", xi)
        c_l, p_l = m.encode("L", xl)
        c_r, p_r_enc = m.encode("R", x_r)
        c_s, p_s_enc = m.encode("S", x_s)
        f_i, f_l = m.map_style("I", p_i), m.map_style("L", p_l)
        loss = 100 * (
            _L1(m.decode("I", c_i, p_i), xi) + _L1(m.decode("L", c_l, p_l), xl)
            + _L1(m.decode("R", c_r, p_r_enc), x_r) + _L1(m.decode("S", c_s, p_s_enc), x_s)
        )
        fakes = {
            ("R", "I"): m.decode("R", c_i, f_i["R"]), ("S", "I"): m.decode("S", c_i, f_i["S"]),
            ("L", "I"): m.decode("L", c_i, f_i["L"]), ("R", "L"): m.decode("R", c_l, f_l["R"]),
            ("S", "L"): m.decode("S", c_l, f_l["S"]), ("I", "L"): m.decode("I", c_l, f_l["I"]),
        }
        content = {"I": c_i, "L": c_l}
        style = {"I": f_i, "L": f_l}
        for (d, src), f in fakes.items():
            c_rec, p_rec = m.encode(d, f)
            loss = loss + 10 * _L1(p_rec, style[src][d]) + _L1(c_rec, content[src])
            loss = loss + _gan_g(m.discriminate(d, f))
        loss = loss + LF.kld_loss([(f_i["R"], p_r_enc), (f_i["S"], p_s_enc)])
        a_i, s_i = m.from_network(fakes["R", "I"]), m.from_network(fakes["S", "I"])
        a_l, s_l = m.from_network(fakes["R", "L"]), m.from_network(fakes["S", "L"])
        loss = loss + 10 * (LF.physical_loss(image, a_i, s_i) + LF.physical_loss(image, a_l, s_l))
        loss = loss + 100 * LF.albedo_alignment_loss(a_i.float(), a_l.detach().float(), mask)
        if self.vgg is not None:
            loss = loss + self.vgg(a_i, image)
        return loss
