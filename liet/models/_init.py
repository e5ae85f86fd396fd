"""Weight initialisation of the reference (docs/reference.md): Kaiming-normal generators, N(0, 0.02) discriminators."""

from __future__ import annotations

from torch import nn

__all__ = ["init_generator_", "init_discriminator_"]


def _convs_and_linears(module: nn.Module):
    for m in module.modules():
        if isinstance(m, (nn.Conv2d, nn.Linear, nn.ConvTranspose2d)):
            yield m


def init_generator_(module: nn.Module) -> nn.Module:
    """Kaiming normal (fan_in, a = 0) weights, zero biases, for convs and linears."""
    for m in _convs_and_linears(module):
        nn.init.kaiming_normal_(m.weight, a=0, mode="fan_in")
        if m.bias is not None:
            nn.init.zeros_(m.bias)
    return module


def init_discriminator_(module: nn.Module) -> nn.Module:
    """N(0, 0.02) weights, zero biases, for convs and linears."""
    for m in _convs_and_linears(module):
        nn.init.normal_(m.weight, 0.0, 0.02)
        if m.bias is not None:
            nn.init.zeros_(m.bias)
    return module
