"""Building blocks shared by every network of the zoo (REFERENCE.md sec. 1).

All blocks work on (B, C, H, W) feature maps. Nothing here mutates a module at run
time: AdaIN parameters are passed to ``forward`` explicitly.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = [
    "ACTIVATIONS",
    "PADDINGS",
    "make_activation",
    "LayerNorm2d",
    "AdaptiveInstanceNorm2d",
    "ConvBlock",
    "ResBlock",
    "ResBlocks",
    "MLP",
]

ACTIVATIONS = ("relu", "lrelu", "prelu", "selu", "tanh", "none")
PADDINGS = ("reflect", "zero", "replicate")
NORMS = ("none", "batch", "instance", "layer", "adain")


def make_activation(name: str) -> nn.Module:
    """The activation module called ``name`` (one of :data:`ACTIVATIONS`); lrelu slope 0.2."""
    if name == "relu":
        return nn.ReLU(inplace=True)
    if name == "lrelu":
        return nn.LeakyReLU(0.2, inplace=True)
    if name == "prelu":
        return nn.PReLU()
    if name == "selu":
        return nn.SELU(inplace=True)
    if name == "tanh":
        return nn.Tanh()
    if name == "none":
        return nn.Identity()
    raise ValueError(f"unknown activation {name!r}; valid: {', '.join(ACTIVATIONS)}")


def _make_padding(name: str, size: int) -> nn.Module:
    if size == 0:
        return nn.Identity()
    if name == "reflect":
        return nn.ReflectionPad2d(size)
    if name == "replicate":
        return nn.ReplicationPad2d(size)
    if name == "zero":
        return nn.ZeroPad2d(size)
    raise ValueError(f"unknown padding {name!r}; valid: {', '.join(PADDINGS)}")


class LayerNorm2d(nn.Module):
    """MUNIT's layer norm (not ``nn.LayerNorm``).

    Per sample, the mean and the *unbiased* standard deviation over all of (C, H, W);
    ``y = (x - mean) / (std + eps) * gamma_c + beta_c``. ``gamma`` starts uniform in
    [0, 1), ``beta`` at 0.

    Args:
        channels: C.
        eps: added to the standard deviation.
    """

    def __init__(self, channels: int, eps: float = 1e-5) -> None:
        super().__init__()
        self.eps = eps
        self.gamma = nn.Parameter(torch.empty(channels).uniform_())
        self.beta = nn.Parameter(torch.zeros(channels))

    def forward(self, x: Tensor) -> Tensor:
        flat = x.reshape(x.shape[0], -1)
        mean = flat.mean(1).view(-1, 1, 1, 1)
        std = flat.std(1).view(-1, 1, 1, 1)
        y = (x - mean) / (std + self.eps)
        return y * self.gamma.view(1, -1, 1, 1) + self.beta.view(1, -1, 1, 1)


class AdaptiveInstanceNorm2d(nn.Module):
    """Instance normalisation whose affine parameters come from outside (AdaIN).

    ``y = IN(x) * weight + bias`` with per-sample, per-channel statistics (biased
    variance, ``eps`` 1e-5). No learned parameters.

    Args:
        channels: C; the block consumes ``2 * C`` AdaIN values: bias first, then weight.
    """

    def __init__(self, channels: int, eps: float = 1e-5) -> None:
        super().__init__()
        self.num_features = channels
        self.eps = eps

    def forward(self, x: Tensor, weight: Tensor, bias: Tensor) -> Tensor:
        """x (B, C, H, W); weight, bias (B, C)."""
        y = F.instance_norm(x, eps=self.eps)
        return y * weight[:, :, None, None] + bias[:, :, None, None]


def _make_norm(name: str, channels: int) -> nn.Module:
    if name == "none":
        return nn.Identity()
    if name == "batch":
        return nn.BatchNorm2d(channels)
    if name == "instance":
        return nn.InstanceNorm2d(channels, affine=False, eps=1e-5)
    if name == "layer":
        return LayerNorm2d(channels)
    if name == "adain":
        return AdaptiveInstanceNorm2d(channels)
    raise ValueError(f"unknown norm {name!r}; valid: {', '.join(NORMS)}")


class ConvBlock(nn.Module):
    """Explicit padding -> conv (with bias, no internal padding) -> norm -> activation.

    Args:
        in_ch, out_ch: channels.
        kernel, stride, padding: of the convolution; ``padding`` is applied explicitly
            with ``pad_type``.
        norm: "none" | "batch" | "instance" | "layer" | "adain" (AdaIN blocks take
            ``adain=(weight, bias)`` in ``forward``).
        activ: one of :data:`ACTIVATIONS`.
        pad_type: "reflect" | "zero" | "replicate".
    """

    def __init__(
        self,
        in_ch: int,
        out_ch: int,
        kernel: int,
        stride: int = 1,
        padding: int = 0,
        norm: str = "none",
        activ: str = "relu",
        pad_type: str = "reflect",
    ) -> None:
        super().__init__()
        self.pad = _make_padding(pad_type, padding)
        self.conv = nn.Conv2d(in_ch, out_ch, kernel, stride, bias=True)
        self.norm = _make_norm(norm, out_ch)
        self.activ = make_activation(activ)
        self.is_adain = norm == "adain"

    def forward(self, x: Tensor, adain: tuple[Tensor, Tensor] | None = None) -> Tensor:
        x = self.conv(self.pad(x))
        x = self.norm(x, *adain) if self.is_adain else self.norm(x)
        return self.activ(x)


class ResBlock(nn.Module):
    """``y = x + B2(B1(x))``: two 3x3 conv blocks, the second without activation."""

    def __init__(self, dim: int, norm: str = "instance", activ: str = "relu", pad_type: str = "reflect"):
        super().__init__()
        self.block1 = ConvBlock(dim, dim, 3, 1, 1, norm=norm, activ=activ, pad_type=pad_type)
        self.block2 = ConvBlock(dim, dim, 3, 1, 1, norm=norm, activ="none", pad_type=pad_type)

    def forward(self, x: Tensor, adain: list[tuple[Tensor, Tensor]] | None = None) -> Tensor:
        if adain is None:
            return x + self.block2(self.block1(x))
        return x + self.block2(self.block1(x, adain[0]), adain[1])


class ResBlocks(nn.Module):
    """``n`` residual blocks in sequence; with ``norm="adain"`` each takes its AdaIN values.

    Attributes:
        num_adain_params: how many AdaIN values one sample needs (0 unless AdaIN):
            2 per channel per conv, consumed in module order, bias before weight.
    """

    def __init__(self, n: int, dim: int, norm: str = "instance", activ: str = "relu", pad_type: str = "reflect"):
        super().__init__()
        self.blocks = nn.ModuleList(ResBlock(dim, norm, activ, pad_type) for _ in range(n))
        self.dim = dim
        self.num_adain_params = 4 * dim * n if norm == "adain" else 0

    def forward(self, x: Tensor, adain_params: Tensor | None = None) -> Tensor:
        """x (B, dim, H, W); adain_params (B, num_adain_params) for AdaIN blocks."""
        if adain_params is None:
            for block in self.blocks:
                x = block(x)
            return x
        chunks = adain_params.split(self.dim, dim=1)  # bias, weight, bias, weight, ...
        for i, block in enumerate(self.blocks):
            b1, w1, b2, w2 = chunks[4 * i : 4 * i + 4]
            x = block(x, [(w1, b1), (w2, b2)])
        return x


class MLP(nn.Module):
    """Linear(in, hidden) + act, (n_blk - 2) x [Linear(hidden, hidden) + act], Linear(hidden, out).

    The input is flattened from dim 1, so style codes (B, S, 1, 1) are accepted.

    Args:
        in_dim, out_dim, hidden: sizes.
        n_blk: number of linear layers (>= 2).
        activ: activation between layers; none after the last.
    """

    def __init__(self, in_dim: int, out_dim: int, hidden: int, n_blk: int, activ: str = "relu"):
        super().__init__()
        if n_blk < 2:
            raise ValueError(f"MLP needs n_blk >= 2 linear layers, got {n_blk}")
        dims = [in_dim] + [hidden] * (n_blk - 1) + [out_dim]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))
        self.activ = make_activation(activ)

    def forward(self, x: Tensor) -> Tensor:
        x = x.flatten(1)
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i < len(self.layers) - 1:
                x = self.activ(x)
        return x
