"""Generators ``G_X``: decode a content code and a style code into an image of domain X.

Registered in ``GENERATORS``: ``adain_decoder`` (MUNIT / USI3D, docs/reference.md; options
:class:`AdaINDecoderOptions`), whose MLP maps the style code to the AdaIN parameters of its
residual blocks.

Example:
    >>> import torch
    >>> from liet.models.generators import AdaINDecoder
    >>> g = AdaINDecoder(out_ch=3, dim=8, style_dim=4, mlp_dim=16)
    >>> g(torch.randn(2, 32, 16, 16), torch.randn(2, 4, 1, 1)).shape
    torch.Size([2, 3, 64, 64])
"""

from __future__ import annotations

from dataclasses import dataclass

import torch.nn.functional as F
from torch import Tensor, nn

from ._registry import GENERATORS
from .config import check_choice, check_min
from .layers import ACTIVATIONS, MLP, PADDINGS, ConvBlock, ResBlocks

__all__ = ["AdaINDecoder", "AdaINDecoderOptions"]


class AdaINDecoder(nn.Module):
    """``n_res`` AdaIN residual blocks, ``n_upsample`` x [nearest x2, 5x5 conv halving the
    width, layer norm, activation], a 7x7 conv to ``out_ch`` and tanh.

    Args:
        out_ch: output channels of the domain.
        dim: width of the *encoder's* first conv; the decoder starts at
            ``dim * 2**n_upsample`` channels.
        style_dim, mlp_dim: the AdaIN MLP is style_dim -> mlp_dim -> mlp_dim -> AdaIN params.

    Shapes:
        content (B, dim * 2**n_upsample, h, w), style (B, style_dim, 1, 1)
        -> (B, out_ch, h * 2**n_upsample, w * 2**n_upsample) in (-1, 1).
    """

    def __init__(
        self,
        out_ch: int,
        dim: int = 64,
        style_dim: int = 32,
        mlp_dim: int = 256,
        n_upsample: int = 2,
        n_res: int = 4,
        activ: str = "relu",
        pad_type: str = "reflect",
    ) -> None:
        super().__init__()
        width = dim * 2**n_upsample
        self.res = ResBlocks(n_res, width, norm="adain", activ=activ, pad_type=pad_type)
        ups = []
        for _ in range(n_upsample):
            ups.append(ConvBlock(width, width // 2, 5, 1, 2, norm="layer", activ=activ, pad_type=pad_type))
            width //= 2
        self.ups = nn.ModuleList(ups)
        self.out = ConvBlock(width, out_ch, 7, 1, 3, norm="none", activ="tanh", pad_type=pad_type)
        self.mlp = MLP(style_dim, self.res.num_adain_params, mlp_dim, n_blk=3, activ=activ)

    def forward(self, content: Tensor, style: Tensor) -> Tensor:
        x = self.res(content, self.mlp(style))
        # = out(up_n(...up_1(interpolate(x)))); each activation is applied after the next
        # upsampling and padding, which it commutes with (ConvBlock.pre_activation)
        activ = None
        for up in self.ups:
            x = up.pre_activation(F.interpolate(x, scale_factor=2.0, mode="nearest"),
                                  activ_in=activ)
            activ = up.activ
        return self.out.activ(self.out.pre_activation(x, activ_in=activ))


@dataclass
class AdaINDecoderOptions:
    """Keys of ``adain_decoder`` (the reference's IIW defaults).

    Attributes:
        dim: the *encoder's* first width (shared): the decoder starts at dim * 2**n_downsample.
        style_dim: length of the style code (shared).
        mlp_dim: hidden width of the AdaIN MLP.
        n_downsample: upsamplings (shared with the content encoder).
        n_res: AdaIN residual blocks.
        activ, pad_type: activation and padding (shared).
    """

    dim: int = 64
    style_dim: int = 32
    mlp_dim: int = 256
    n_downsample: int = 2
    n_res: int = 4
    activ: str = "relu"
    pad_type: str = "reflect"

    def validate(self) -> None:
        check_min(self, "mlp_dim", 1)
        check_min(self, "n_res", 0)
        check_choice(self, "activ", ACTIVATIONS)
        check_choice(self, "pad_type", PADDINGS)


@GENERATORS.register(options=AdaINDecoderOptions)
def adain_decoder(out_ch: int, opts: AdaINDecoderOptions) -> AdaINDecoder:
    """MUNIT/USI3D AdaIN decoder with its style MLP."""
    return AdaINDecoder(out_ch, opts.dim, opts.style_dim, opts.mlp_dim, opts.n_downsample,
                        opts.n_res, opts.activ, opts.pad_type)
