"""Content and style encoders ``E^c_X`` and ``E^p_X`` (MUNIT / USI3D, see docs/reference.md).

Registered in ``ENCODERS`` with their options: ``munit_content``
(:class:`MunitContentOptions`) and ``munit_style`` (:class:`MunitStyleOptions`).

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

from dataclasses import dataclass

from torch import Tensor, nn

from ._registry import ENCODERS
from .config import check_choice, check_min
from .layers import ACTIVATIONS, PADDINGS, ConvBlock, ResBlocks, run_chain

__all__ = ["ContentEncoder", "MunitContentOptions", "MunitStyleOptions", "StyleEncoder"]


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


@dataclass
class MunitContentOptions:
    """Keys of ``munit_content`` (the reference's IIW defaults).

    Attributes:
        dim: width of the first conv (shared: the content code has dim * 2**n_downsample
            channels).
        n_downsample: stride-2 convolutions (shared with the generator).
        n_res: residual blocks.
        activ, pad_type: activation and padding (shared with the other generator parts).
    """

    dim: int = 64
    n_downsample: int = 2
    n_res: int = 4
    activ: str = "relu"
    pad_type: str = "reflect"

    def validate(self) -> None:
        check_min(self, "n_res", 0)
        check_choice(self, "activ", ACTIVATIONS)
        check_choice(self, "pad_type", PADDINGS)


@dataclass
class MunitStyleOptions:
    """Keys of ``munit_style`` (the reference's IIW defaults).

    Attributes:
        dim: width of the first conv (shared with the content encoder).
        style_dim: length of the style code (shared).
        style_n_downsample: stride-2 convolutions of the style encoder.
        activ, pad_type: activation and padding (shared).
    """

    dim: int = 64
    style_dim: int = 32
    style_n_downsample: int = 4
    activ: str = "relu"
    pad_type: str = "reflect"

    def validate(self) -> None:
        check_min(self, "style_n_downsample", 0)
        check_choice(self, "activ", ACTIVATIONS)
        check_choice(self, "pad_type", PADDINGS)


@ENCODERS.register(options=MunitContentOptions)
def munit_content(in_ch: int, opts: MunitContentOptions) -> ContentEncoder:
    """MUNIT/USI3D content encoder (instance norm)."""
    return ContentEncoder(in_ch, opts.dim, opts.n_downsample, opts.n_res, opts.activ, opts.pad_type)


@ENCODERS.register(options=MunitStyleOptions)
def munit_style(in_ch: int, opts: MunitStyleOptions) -> StyleEncoder:
    """MUNIT/USI3D style encoder (no norm, 4 downsamplings)."""
    return StyleEncoder(in_ch, opts.dim, opts.style_dim, opts.style_n_downsample, opts.activ,
                        opts.pad_type)
