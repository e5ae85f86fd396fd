"""Content and style encoders ``E^c_X`` and ``E^p_X`` (REFERENCE.md sec. 2).

Registered in ``ENCODERS``: ``munit_content`` and ``munit_style``.

Example:
    >>> import torch
    >>> from liet.models.encoders import ContentEncoder, StyleEncoder
    >>> x = torch.rand(1, 3, 64, 64) * 2 - 1
    >>> ContentEncoder(3, dim=8)(x).shape
    torch.Size([1, 32, 16, 16])
    >>> StyleEncoder(3, dim=8, style_dim=4)(x).shape
    torch.Size([1, 4, 1, 1])
"""

from __future__ import annotations

from torch import Tensor, nn

from ._registry import ENCODERS
from .layers import ConvBlock, ResBlocks, run_chain

__all__ = ["ContentEncoder", "StyleEncoder"]


class ContentEncoder(nn.Module):
    """7x7 conv, ``n_downsample`` 4x4 stride-2 convs doubling the width, ``n_res`` residual
    blocks; instance norm throughout.

    Args:
        in_ch: input channels (3 for RGB, 1 for LiDAR intensity, 4 for RGB + intensity).
        dim: width of the first conv; the output has ``dim * 2**n_downsample`` channels.

    Shapes:
        (B, in_ch, H, W) in [-1, 1] -> (B, dim * 2**n_downsample, H / 2**n_downsample, W / ...).
    """

    def __init__(
        self,
        in_ch: int,
        dim: int = 64,
        n_downsample: int = 2,
        n_res: int = 4,
        activ: str = "relu",
        pad_type: str = "reflect",
        norm: str = "instance",
    ) -> None:
        super().__init__()
        blocks = [ConvBlock(in_ch, dim, 7, 1, 3, norm=norm, activ=activ, pad_type=pad_type)]
        for _ in range(n_downsample):
            blocks.append(ConvBlock(dim, 2 * dim, 4, 2, 1, norm=norm, activ=activ, pad_type=pad_type))
            dim *= 2
        self.blocks = nn.Sequential(*blocks)
        self.res = ResBlocks(n_res, dim, norm=norm, activ=activ, pad_type=pad_type)
        self.out_channels = dim

    def forward(self, x: Tensor) -> Tensor:
        x, activ = run_chain(self.blocks, x)  # = self.blocks(x) (see run_chain)
        return self.res(activ(x))


class StyleEncoder(nn.Module):
    """7x7 conv, ``n_downsample`` 4x4 stride-2 convs (the first two double the width), no
    norm, global average pooling and a 1x1 conv to ``style_dim``.

    Shapes:
        (B, in_ch, H, W) in [-1, 1] -> (B, style_dim, 1, 1).
    """

    def __init__(
        self,
        in_ch: int,
        dim: int = 64,
        style_dim: int = 32,
        n_downsample: int = 4,
        activ: str = "relu",
        pad_type: str = "reflect",
        norm: str = "none",
    ) -> None:
        super().__init__()
        blocks = [ConvBlock(in_ch, dim, 7, 1, 3, norm=norm, activ=activ, pad_type=pad_type)]
        for i in range(n_downsample):
            out = 2 * dim if i < 2 else dim
            blocks.append(ConvBlock(dim, out, 4, 2, 1, norm=norm, activ=activ, pad_type=pad_type))
            dim = out
        self.blocks = nn.Sequential(*blocks)
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.head = nn.Conv2d(dim, style_dim, 1)
        self.style_dim = style_dim

    def forward(self, x: Tensor) -> Tensor:
        x, activ = run_chain(self.blocks, x)  # = self.blocks(x) (see run_chain)
        return self.head(self.pool(activ(x)))


@ENCODERS.register
def munit_content(in_ch: int, dim: int = 64, n_downsample: int = 2, n_res: int = 4,
                  activ: str = "relu", pad_type: str = "reflect", **_: object) -> ContentEncoder:
    """MUNIT/USI3D content encoder (instance norm)."""
    return ContentEncoder(in_ch, dim, n_downsample, n_res, activ, pad_type)


@ENCODERS.register
def munit_style(in_ch: int, dim: int = 64, style_dim: int = 32, style_n_downsample: int = 4,
                activ: str = "relu", pad_type: str = "reflect", **_: object) -> StyleEncoder:
    """MUNIT/USI3D style encoder (no norm, 4 downsamplings)."""
    return StyleEncoder(in_ch, dim, style_dim, style_n_downsample, activ, pad_type)
