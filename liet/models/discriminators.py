"""Discriminators ``D_X`` (MUNIT / USI3D, docs/reference.md).

Registered in ``DISCRIMINATORS``: ``multiscale`` (options :class:`MultiScaleOptions`).

Example:
    >>> import torch
    >>> from liet.models.discriminators import MultiScaleDiscriminator
    >>> d = MultiScaleDiscriminator(3, dim=8)
    >>> [m.shape[-1] for m in d(torch.randn(1, 3, 64, 64))]
    [4, 2, 1]
"""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor, nn

from ._registry import DISCRIMINATORS
from .config import check_choice, check_min
from .layers import ACTIVATIONS, NORMS, PADDINGS, ConvBlock, run_chain

__all__ = ["MultiScaleDiscriminator", "MultiScaleOptions", "PatchDiscriminator"]


class PatchDiscriminator(nn.Module):
    """``n_layer`` 4x4 stride-2 conv blocks (the width doubling after the first) and a 1x1
    conv to one logit per patch. (B, in_ch, H, W) -> (B, 1, H / 2**n_layer, W / 2**n_layer)."""

    def __init__(self, in_ch: int, dim: int = 64, n_layer: int = 4, norm: str = "none",
                 activ: str = "lrelu", pad_type: str = "reflect") -> None:
        super().__init__()
        blocks = [ConvBlock(in_ch, dim, 4, 2, 1, norm=norm, activ=activ, pad_type=pad_type)]
        for _ in range(n_layer - 1):
            blocks.append(ConvBlock(dim, 2 * dim, 4, 2, 1, norm=norm, activ=activ, pad_type=pad_type))
            dim *= 2
        self.blocks = nn.Sequential(*blocks)
        self.head = nn.Conv2d(dim, 1, 1)

    def forward(self, x: Tensor) -> Tensor:
        x, activ = run_chain(self.blocks, x)  # = self.blocks(x) (see run_chain)
        return self.head(activ(x))


class MultiScaleDiscriminator(nn.Module):
    """``num_scales`` patch discriminators on the input and its 3x3/stride-2 average-pooled
    copies (padding 1, ``count_include_pad=False``).

    Returns:
        list of ``num_scales`` maps (B, 1, h_k, w_k), finest first (raw logits / scores).
    Crops must be at least ``2**(n_layer + num_scales - 1)`` pixels on each side.
    """

    def __init__(self, in_ch: int, dim: int = 64, n_layer: int = 4, num_scales: int = 3,
                 norm: str = "none", activ: str = "lrelu", pad_type: str = "reflect") -> None:
        super().__init__()
        self.scales = nn.ModuleList(
            PatchDiscriminator(in_ch, dim, n_layer, norm, activ, pad_type) for _ in range(num_scales)
        )
        self.downsample = nn.AvgPool2d(3, stride=2, padding=1, count_include_pad=False)

    def forward(self, x: Tensor) -> list[Tensor]:
        outputs = []
        for i, scale in enumerate(self.scales):
            if i:
                x = self.downsample(x)
            outputs.append(scale(x))
        return outputs


@dataclass
class MultiScaleOptions:
    """Keys of ``multiscale`` (the reference's IIW defaults; ``dis_`` keeps them apart from
    the generator side's).

    Attributes:
        dis_dim: width of the first convolution.
        dis_n_layer: stride-2 conv blocks per scale.
        dis_num_scales: scales (the input and its 2x, 4x, ... average-pooled copies).
        dis_norm, dis_activ, dis_pad_type: normalisation, activation and padding.
    """

    dis_dim: int = 64
    dis_n_layer: int = 4
    dis_num_scales: int = 3
    dis_norm: str = "none"
    dis_activ: str = "lrelu"
    dis_pad_type: str = "reflect"

    def validate(self) -> None:
        for key in ("dis_dim", "dis_n_layer", "dis_num_scales"):
            check_min(self, key, 1)
        check_choice(self, "dis_norm", NORMS)
        check_choice(self, "dis_activ", ACTIVATIONS)
        check_choice(self, "dis_pad_type", PADDINGS)

    def min_size(self) -> int:
        """The smallest input side: the coarsest scale must survive ``dis_n_layer`` halvings."""
        return 2 ** (self.dis_n_layer + self.dis_num_scales - 1)


@DISCRIMINATORS.register(options=MultiScaleOptions)
def multiscale(in_ch: int, opts: MultiScaleOptions) -> MultiScaleDiscriminator:
    """MUNIT/USI3D multi-scale LSGAN discriminator."""
    return MultiScaleDiscriminator(in_ch, opts.dis_dim, opts.dis_n_layer, opts.dis_num_scales,
                                   opts.dis_norm, opts.dis_activ, opts.dis_pad_type)
