"""Style mappings (REFERENCE.md sec. 2, LIET sec. 4).

- :class:`StyleMapping` ``f_X``: one style code -> ``k`` domain style codes (USI3D's f_I
  has k = 2: albedo, shade; LIET's f_I and f_L have k = 3).
- :class:`StyleMerger`: USI3D's inverse mapping, [albedo style, shade style] -> image style.

Registered in ``MAPPINGS``: ``mlp_mapping``, ``mlp_merger``.

Example:
    >>> import torch
    >>> from liet.models.mappings import StyleMapping
    >>> f = StyleMapping(style_dim=4, targets=("R", "S"), mlp_dim=16, n_layer=3)
    >>> {k: tuple(v.shape) for k, v in f(torch.randn(2, 4, 1, 1)).items()}
    {'R': (2, 4, 1, 1), 'S': (2, 4, 1, 1)}
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from ._registry import MAPPINGS
from .layers import MLP

__all__ = ["StyleMapping", "StyleMerger"]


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


@MAPPINGS.register
def mlp_mapping(style_dim: int = 32, targets: tuple[str, ...] = ("R", "S"), mlp_dim: int = 256,
                n_layer: int = 5, activ: str = "relu", **_: object) -> StyleMapping:
    return StyleMapping(style_dim, targets, mlp_dim, n_layer, activ)


@MAPPINGS.register
def mlp_merger(style_dim: int = 32, mlp_dim: int = 256, n_layer: int = 5, activ: str = "relu",
               **_: object) -> StyleMerger:
    return StyleMerger(style_dim, mlp_dim, n_layer, activ)
