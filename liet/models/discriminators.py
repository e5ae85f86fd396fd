"""Discriminators ``D_X`` (REFERENCE.md sec. 2). Registered: ``multiscale``.

Example:
    >>> import torch
    >>> from liet.models.discriminators import MultiScaleDiscriminator
    >>> d = MultiScaleDiscriminator(3, dim=8)
    >>> [m.shape[-1] for m in d(torch.randn(1, 3, 64, 64))]
    [4, 2, 1]
"""

from __future__ import annotations

from torch import Tensor, nn

from ._registry import DISCRIMINATORS
from .layers import ConvBlock, run_chain

__all__ = ["PatchDiscriminator", "MultiScaleDiscriminator"]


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


@DISCRIMINATORS.register
def multiscale(in_ch: int, dis_dim: int = 64, dis_n_layer: int = 4, dis_num_scales: int = 3,
               dis_norm: str = "none", dis_activ: str = "lrelu", dis_pad_type: str = "reflect",
               **_: object) -> MultiScaleDiscriminator:
    """MUNIT/USI3D multi-scale LSGAN discriminator."""
    return MultiScaleDiscriminator(in_ch, dis_dim, dis_n_layer, dis_num_scales, dis_norm,
                                   dis_activ, dis_pad_type)
