"""Style mappings (USI3D's f_I and its inverse; LIET sec. 4's f_I and f_L).

- :class:`StyleMapping` ``f_X``: one style code -> ``k`` domain style codes (USI3D's f_I
  has k = 2: albedo, shade; LIET's f_I and f_L have k = 3).
- :class:`StyleMerger`: USI3D's inverse mapping, [albedo style, shade style] -> image style.

Registered in ``MAPPINGS``: ``mlp_mapping`` and ``mlp_merger``, both with
:class:`MLPMappingOptions`.

Example:
    >>> import torch
    >>> from liet.models.mappings import StyleMapping
    >>> f = StyleMapping(style_dim=4, targets=("R", "S"), mlp_dim=16, n_layer=3)
    >>> {k: tuple(v.shape) for k, v in f(torch.randn(2, 4, 1, 1)).items()}
    {'R': (2, 4, 1, 1), 'S': (2, 4, 1, 1)}
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from ._registry import MAPPINGS
from .config import check_choice, check_min
from .layers import ACTIVATIONS, MLP

__all__ = ["MLPMappingOptions", "StyleMapping", "StyleMerger"]


class StyleMapping(nn.Module):
    """MLP style_dim -> k * style_dim (hidden ``mlp_dim``, ``n_layer`` linear layers), split in
    k codes in the order of ``targets``.

    Shapes:
        (B, style_dim, 1, 1) -> {target: (B, style_dim, 1, 1)}.
    """

    def __init__(self, style_dim: int, targets: tuple[str, ...], mlp_dim: int = 256,
                 n_layer: int = 5, activ: str = "relu") -> None:
        super().__init__()
        self.targets = tuple(targets)
        self.style_dim = style_dim
        self.mlp = MLP(style_dim, style_dim * len(self.targets), mlp_dim, n_layer, activ)

    def forward(self, style: Tensor) -> dict[str, Tensor]:
        codes = self.mlp(style).split(self.style_dim, dim=1)
        return {t: c[:, :, None, None] for t, c in zip(self.targets, codes)}


class StyleMerger(nn.Module):
    """MLP 2 * style_dim -> style_dim over [albedo style, shade style].

    Shapes:
        (B, style_dim, 1, 1) x 2 -> (B, style_dim, 1, 1).
    """

    def __init__(self, style_dim: int, mlp_dim: int = 256, n_layer: int = 5, activ: str = "relu"):
        super().__init__()
        self.mlp = MLP(2 * style_dim, style_dim, mlp_dim, n_layer, activ)

    def forward(self, style_r: Tensor, style_s: Tensor) -> Tensor:
        return self.mlp(torch.cat([style_r.flatten(1), style_s.flatten(1)], 1))[:, :, None, None]


@dataclass
class MLPMappingOptions:
    """Keys of ``mlp_mapping`` and ``mlp_merger`` (the reference's IIW defaults).

    Attributes:
        style_dim: length of a style code (shared).
        mlp_dim: hidden width.
        n_layer: linear layers (at least 2).
        activ: activation (shared).
    """

    style_dim: int = 32
    mlp_dim: int = 256
    n_layer: int = 5
    activ: str = "relu"

    def validate(self) -> None:
        check_min(self, "mlp_dim", 1)
        check_min(self, "n_layer", 2)
        check_choice(self, "activ", ACTIVATIONS)


@MAPPINGS.register(options=MLPMappingOptions)
def mlp_mapping(targets: tuple[str, ...], opts: MLPMappingOptions) -> StyleMapping:
    """MLP style mapping: one style code -> one code per target."""
    return StyleMapping(opts.style_dim, targets, opts.mlp_dim, opts.n_layer, opts.activ)


@MAPPINGS.register(options=MLPMappingOptions)
def mlp_merger(targets: tuple[str, ...], opts: MLPMappingOptions) -> StyleMerger:
    """USI3D's inverse mapping: the albedo and shade codes (``targets``) -> the image code."""
    if len(targets) != 2:
        raise ValueError(f"mlp_merger merges two style codes, got targets {targets}")
    return StyleMerger(opts.style_dim, opts.mlp_dim, opts.n_layer, opts.activ)
