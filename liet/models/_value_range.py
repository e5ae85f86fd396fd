"""The one place where the public [0, 1] range meets the networks' range (docs/reference.md).

- ``"signed"`` (liet's models): networks see ``x * 2 - 1``.
- ``"unit"`` (checkpoints converted from the USI3D reference): networks see [0, 1] as is.

In both conventions generators end in tanh and an output ``y`` means ``(y + 1) / 2``.
"""

from __future__ import annotations

from torch import Tensor

INPUT_RANGES = ("signed", "unit")


def check_input_range(name: str) -> str:
    if name not in INPUT_RANGES:
        raise ValueError(f"input_range must be one of {INPUT_RANGES}, got {name!r}")
    return name


def to_network(x: Tensor, input_range: str = "signed") -> Tensor:
    """[0, 1] values -> what the networks take."""
    return x * 2 - 1 if input_range == "signed" else x


def from_network(y: Tensor) -> Tensor:
    """Generator output (tanh, in (-1, 1)) -> [0, 1]."""
    return (y + 1) * 0.5
