"""The generic intrinsic-decomposition GAN that USI3D, IID-LI and LIET are built from.

A model is a set of *domains* (I = image, L = LiDAR intensity, R = albedo, S = shade),
each with its own content encoder ``E^c_X``, style encoder ``E^p_X`` and generator
``G_X``; style *mappings* ``f_X`` from one domain's style code to the codes of
others; *discriminators* ``D_X``; and optionally USI3D's inverse mapping (merger) and
IID-LI's densification module. An :class:`Architecture` says which of these a model
has; the parts come from the registries (each with its own options, composed into the
model's :class:`~liet.models.config.ModelConfig`), so swapping one is a config change.
:func:`register_architecture` registers a model built this way (how ``usi3d``, ``iid_li``
and ``liet`` are registered, :mod:`liet.models.zoo`).

Inference (:meth:`IntrinsicModel.decompose`) uses only the image path:
``c_I, p_I = E_I(x_I)``, ``p_RI, p_SI = f_I(p_I)``, albedo = G_R(c_I, p_RI),
shade = G_S(c_I, p_SI).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn

from . import _value_range
from ._init import init_discriminator_, init_generator_
from ._registry import DENSIFIERS, DISCRIMINATORS, ENCODERS, GENERATORS, MAPPINGS, register_model
from .base import DecompositionModel
from .config import ModelConfig

__all__ = ["Architecture", "ArchitectureConfig", "Domain", "IntrinsicModel",
           "register_architecture"]


@dataclass(frozen=True)
class Architecture:
    """Which parts a model has.

    Attributes:
        domains: domain name -> channels of its images (network side).
        mappings: source domain -> target domains of its style mapping, in code order.
        discriminators: domains that have a discriminator.
        merger: whether the model has USI3D's inverse mapping (R, S -> I).
        densifier: whether domain I is RGB + densified LiDAR (IID-LI).
    """

    domains: dict[str, int]
    mappings: dict[str, tuple[str, ...]]
    discriminators: tuple[str, ...]
    merger: bool = False
    densifier: bool = False

    def slots(self) -> tuple[str, ...]:
        """The config slots (:data:`liet.models.config.SLOTS`) this architecture builds."""
        slots = ["content_encoder", "style_encoder", "generator"]
        slots += ["discriminator"] * bool(self.discriminators) + ["mapping"] * bool(self.mappings)
        slots += ["merger"] * self.merger + ["densifier"] * self.densifier
        return tuple(slots)


class Domain(nn.Module):
    """One domain's content encoder, style encoder and generator (decoder + AdaIN MLP)."""

    def __init__(self, content_encoder: nn.Module, style_encoder: nn.Module, generator: nn.Module):
        super().__init__()
        self.content_encoder = content_encoder
        self.style_encoder = style_encoder
        self.generator = generator

    def encode(self, x: Tensor) -> tuple[Tensor, Tensor]:
        return self.content_encoder(x), self.style_encoder(x)

    def decode(self, content: Tensor, style: Tensor) -> Tensor:
        return self.generator(content, style)


class IntrinsicModel(DecompositionModel):
    """A model assembled from registry parts according to an :class:`Architecture`.

    Args:
        name: registry name of the model ("usi3d", "liet", "iid_li", ...).
        arch: the parts it has.
        config: sizes and part names.

    All ``encode``/``decode``/``discriminate`` methods work in network space (see
    :meth:`to_network`); ``decompose`` takes and returns [0, 1].

    Attributes:
        size_multiple: image sides are padded to a multiple of this: ``2**n_downsample``
            and what each part needs (IID-LI's U-Net: 4).
    """

    def __init__(self, name: str, arch: Architecture, config: ModelConfig) -> None:
        super().__init__()
        self.arch = arch
        self.cfg = config
        self.name = name
        self.needs_lidar = arch.densifier
        self.size_multiple, _ = config.input_requirements(arch.slots())
        opts = {slot: config.part_options(slot) for slot in arch.slots()}
        self.domains = nn.ModuleDict(
            {
                d: Domain(
                    ENCODERS.build(config.content_encoder, ch, opts["content_encoder"]),
                    ENCODERS.build(config.style_encoder, ch, opts["style_encoder"]),
                    GENERATORS.build(config.generator, ch, opts["generator"]),
                )
                for d, ch in arch.domains.items()
            }
        )
        self.mappings = nn.ModuleDict(
            {
                src: MAPPINGS.build(config.mapping, tuple(targets), opts["mapping"])
                for src, targets in arch.mappings.items()
            }
        )
        self.merger = (MAPPINGS.build(config.merger, ("R", "S"), opts["merger"])
                       if arch.merger else None)
        self.densifier = DENSIFIERS.build(config.densifier, opts["densifier"]) if arch.densifier else None
        self.discriminators = nn.ModuleDict(
            {d: DISCRIMINATORS.build(config.discriminator, arch.domains[d], opts["discriminator"])
             for d in arch.discriminators}
        )
        self.reset_parameters()

    # ----------------------------------------------------------------- metadata
    @property
    def config(self) -> dict[str, Any]:
        """JSON-able config: ``{"name": ..., **ModelConfig}`` (enough to rebuild the model)."""
        return {"name": self.name, **self.cfg.to_dict()}

    @property
    def domain_channels(self) -> dict[str, int]:
        return dict(self.arch.domains)

    @property
    def discriminator_names(self) -> tuple[str, ...]:
        return tuple(self.arch.discriminators)

    def reset_parameters(self) -> None:
        """Kaiming-normal generator side, N(0, 0.02) discriminators (the reference's init)."""
        for m in self.generator_modules():
            init_generator_(m)
        init_discriminator_(self.discriminators)

    def generator_modules(self) -> Iterator[nn.Module]:
        yield self.domains
        yield self.mappings
        if self.merger is not None:
            yield self.merger
        if self.densifier is not None:
            yield self.densifier

    def generator_parameters(self) -> Iterator[nn.Parameter]:
        """Everything the generator step optimises (encoders, generators, mappings, ...)."""
        for m in self.generator_modules():
            yield from m.parameters()

    def discriminator_parameters(self) -> Iterator[nn.Parameter]:
        return self.discriminators.parameters()

    # ----------------------------------------------------------------- value range
    def to_network(self, x: Tensor) -> Tensor:
        """[0, 1] -> network input range."""
        return _value_range.to_network(x, self.cfg.input_range)

    @staticmethod
    def from_network(y: Tensor) -> Tensor:
        """Generator output in (-1, 1) -> [0, 1]."""
        return _value_range.from_network(y)

    # ----------------------------------------------------------------- parts
    def _domain(self, d: str) -> Domain:
        try:
            return self.domains[d]
        except KeyError:
            raise KeyError(f"{self.name} has no domain {d!r}; domains: {list(self.domains)}") from None

    def encode(self, domain: str, x: Tensor) -> tuple[Tensor, Tensor]:
        """(B, C_d, H, W) network-space -> (content (B, dim * 2**n_downsample,
        H / 2**n_downsample, W / 2**n_downsample), style (B, style_dim, 1, 1))."""
        return self._domain(domain).encode(x)

    def encode_content(self, domain: str, x: Tensor) -> Tensor:
        return self._domain(domain).content_encoder(x)

    def encode_style(self, domain: str, x: Tensor) -> Tensor:
        return self._domain(domain).style_encoder(x)

    def decode(self, domain: str, content: Tensor, style: Tensor) -> Tensor:
        """Content and style code -> (B, C_d, H, W) tanh values."""
        return self._domain(domain).decode(content, style)

    def map_style(self, source: str, style: Tensor) -> dict[str, Tensor]:
        """``f_source``: style (B, S, 1, 1) -> {target domain: style (B, S, 1, 1)}."""
        try:
            mapping = self.mappings[source]
        except KeyError:
            raise KeyError(f"{self.name} has no style mapping from {source!r}; "
                           f"mappings: {list(self.mappings)}") from None
        return mapping(style)

    def merge_style(self, style_r: Tensor, style_s: Tensor) -> Tensor:
        """USI3D's inverse mapping: albedo and shade styles -> image style."""
        if self.merger is None:
            raise AttributeError(f"{self.name} has no style merger")
        return self.merger(style_r, style_s)

    def _discriminator(self, domain: str) -> nn.Module:
        try:
            return self.discriminators[domain]
        except KeyError:
            raise KeyError(f"{self.name} has no discriminator for {domain!r}; "
                           f"discriminators: {list(self.discriminators)}") from None

    def discriminate(self, domain: str, x: Tensor) -> list[Tensor]:
        """``D_domain(x)``: list of per-scale maps (B, 1, h_k, w_k)."""
        return self._discriminator(domain)(x)

    def discriminate_many(self, domain: str, xs: list[Tensor]) -> list[list[Tensor]]:
        """``[D_domain(x) for x in xs]``, computed as one call on the inputs stacked along
        the batch where that gives the same values.

        Each ``x`` is (B_i, C, H, W) with the same C, H, W; the result holds, per input, its
        list of per-scale maps (B_i, 1, h_k, w_k) (views of the stacked call's maps). The
        stacked call is the same function per sample -- a discriminator treats samples
        independently unless it holds a batch-statistics norm in training mode (e.g.
        ``dis_norm: batch``), and then each input is scored on its own -- so the values and
        gradients are those of the separate calls up to rounding. At the small presets'
        batch of 1 a discriminator call is mostly per-op overhead: one call on three
        samples takes ~0.6x the time of three calls (``benchmarks/RESULTS.md``).
        """
        dis = self._discriminator(domain)
        shapes = {tuple(x.shape[1:]) for x in xs}
        if len(xs) < 2 or len(shapes) > 1 or _mixes_samples(dis):
            return [dis(x) for x in xs]
        sizes = [x.shape[0] for x in xs]
        per_scale = [out.split(sizes) for out in dis(torch.cat(xs))]
        return [list(maps) for maps in zip(*per_scale)]

    def densify(self, lidar: Tensor, mask: Tensor, image: Tensor) -> Tensor:
        """IID-LI: sparse intensity, its mask and the RGB image (all [0, 1]) -> dense intensity
        (B, 1, H, W) in [0, 1]: observed values where the mask is 1, the U-Net's elsewhere."""
        if self.densifier is None:
            raise AttributeError(f"{self.name} has no densification module")
        pred = self.densifier(lidar, mask, image)
        return mask * lidar + (1 - mask) * pred

    def prepare_image(self, image: Tensor, lidar: Tensor | None = None,
                      mask: Tensor | None = None) -> Tensor:
        """Domain I's network input: ``to_network(image)``; for IID-LI, RGB and the densified
        LiDAR intensity concatenated (B, 4, H, W)."""
        x = self.to_network(image)
        if self.densifier is None:
            return x
        if lidar is None:
            raise ValueError(f"{self.name} needs the LiDAR intensity (B, 1, H, W) with the image")
        if mask is None:
            mask = (lidar > 0).to(lidar.dtype)
        return torch.cat([x, self.to_network(self.densify(lidar, mask, image))], 1)

    # ----------------------------------------------------------------- inference
    def _decompose(self, image: Tensor, lidar: Tensor | None, mask: Tensor | None):
        content, style = self.encode("I", self.prepare_image(image, lidar, mask))
        codes = self.map_style("I", style)
        albedo = self.from_network(self.decode("R", content, codes["R"]))
        shade = self.from_network(self.decode("S", content, codes["S"]))
        return albedo, shade

    def forward(self, image: Tensor, lidar: Tensor | None = None,
                mask: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Differentiable image path (no checks, no padding): [0, 1] in, [0, 1] out."""
        return self._decompose(image, lidar, mask)

    def inference_modules(self) -> dict[str, nn.Module]:
        """The modules single-image inference uses: E_I (both), f_I, G_R, G_S."""
        mods = {
            "I.content_encoder": self.domains["I"].content_encoder,
            "I.style_encoder": self.domains["I"].style_encoder,
            "f_I": self.mappings["I"],
            "R.generator": self.domains["R"].generator,
            "S.generator": self.domains["S"].generator,
        }
        if self.densifier is not None:
            mods["densifier"] = self.densifier
        return mods

    def extra_repr(self) -> str:
        return f"name={self.name!r}, domains={self.arch.domains}"


class ArchitectureConfig:
    """What :func:`register_architecture` registers as a model's config hook: it checks a
    config without building the model.

    Args:
        name: the model's registry name (used in messages).
        arch: its architecture.
    """

    def __init__(self, name: str, arch: Architecture) -> None:
        self.name, self.arch = name, arch

    def __call__(self, overrides: Mapping[str, Any]) -> ModelConfig:
        """The complete, checked config (see :meth:`ModelConfig.from_overrides`)."""
        return ModelConfig.from_overrides(self.name, overrides)

    def input_requirements(self, config: ModelConfig) -> tuple[int, int]:
        """``(multiple, min_size)``: image sides are padded to a multiple of ``multiple``;
        training crops need sides of at least ``min_size`` that are multiples of it."""
        return config.input_requirements(self.arch.slots())


def register_architecture(name: str, arch: Architecture, summary: str) -> None:
    """Register ``name`` in ``MODELS``: an :class:`IntrinsicModel` with architecture ``arch``
    whose config is composed of the parts it names (``liet.create_model(name, **overrides)``).

    Args:
        summary: one line for ``liet ls`` (the builder's docstring).
    """
    hook = ArchitectureConfig(name, arch)

    def build(**overrides: Any) -> IntrinsicModel:
        return IntrinsicModel(name, arch, hook(overrides))

    build.__name__ = build.__qualname__ = name
    build.__doc__ = summary
    register_model(build, name=name, config=hook)


def _mixes_samples(module: nn.Module) -> bool:
    """Whether ``module``'s output for one sample depends on the other samples of its batch:
    a batch-statistics norm (BatchNorm, SyncBatchNorm) in training mode or without running
    statistics."""
    return any(isinstance(m, nn.modules.batchnorm._BatchNorm)
               and (m.training or not m.track_running_stats) for m in module.modules())
