"""Typed configuration shared by the learned models of the zoo.

Key names follow the USI3D reference where it has them (``dim``, ``style_dim``,
``mlp_dim``, ``n_layer``, ``n_res``, ``n_downsample``, ``activ``, ``pad_type``);
discriminator keys carry a ``dis_`` prefix. The defaults are the reference's
real-image (IIW) configuration.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from ._value_range import check_input_range
from .layers import ACTIVATIONS, PADDINGS

__all__ = ["ModelConfig"]


@dataclass
class ModelConfig:
    """Sizes, part names and conventions of a model.

    Attributes:
        dim: width of the encoders' first convolution (content code: dim * 2**n_downsample).
        style_dim: length of a style code.
        mlp_dim: hidden width of the AdaIN MLP and of the style mappings.
        n_layer: linear layers of the style mappings (f_I, f_L, merger).
        n_res: residual blocks in the content encoder and the decoder.
        n_downsample: stride-2 convolutions of the content encoder.
        style_n_downsample: stride-2 convolutions of the style encoder.
        activ, pad_type: activation and padding of the generators.
        content_encoder, style_encoder, generator, discriminator, mapping, merger:
            registry names of the parts (see ``liet.models.list_parts``).
        dis_dim, dis_n_layer, dis_num_scales, dis_norm, dis_activ, dis_pad_type:
            discriminator settings.
        densifier_width: IID-LI's densification U-Net width.
        input_range: "signed" (networks see x * 2 - 1) or "unit" (USI3D reference).
    """

    dim: int = 64
    style_dim: int = 32
    mlp_dim: int = 256
    n_layer: int = 5
    n_res: int = 4
    n_downsample: int = 2
    style_n_downsample: int = 4
    activ: str = "relu"
    pad_type: str = "reflect"
    content_encoder: str = "munit_content"
    style_encoder: str = "munit_style"
    generator: str = "adain_decoder"
    discriminator: str = "multiscale"
    mapping: str = "mlp_mapping"
    merger: str = "mlp_merger"
    dis_dim: int = 64
    dis_n_layer: int = 4
    dis_num_scales: int = 3
    dis_norm: str = "none"
    dis_activ: str = "lrelu"
    dis_pad_type: str = "reflect"
    densifier_width: int = 32
    input_range: str = "signed"

    @classmethod
    def from_overrides(cls, model_name: str, overrides: dict[str, Any]) -> ModelConfig:
        """Defaults updated by ``overrides``; unknown keys and wrong types raise errors."""
        fields = {f.name: f for f in dataclasses.fields(cls)}
        cfg = cls()
        for key, value in overrides.items():
            if key not in fields:
                raise TypeError(
                    f"{model_name}: unknown config key {key!r}; valid keys: {', '.join(fields)}"
                )
            default = getattr(cfg, key)
            if isinstance(default, int) and not isinstance(default, bool):
                if isinstance(value, bool) or not isinstance(value, int):
                    raise TypeError(f"{model_name}: config key {key!r} must be an int, got {value!r}")
            elif isinstance(default, str) and not isinstance(value, str):
                raise TypeError(f"{model_name}: config key {key!r} must be a str, got {value!r}")
            setattr(cfg, key, value)
        cfg.validate(model_name)
        return cfg

    def validate(self, model_name: str = "model") -> None:
        if self.activ not in ACTIVATIONS:
            raise ValueError(f"{model_name}: activ must be one of {ACTIVATIONS}, got {self.activ!r}")
        if self.pad_type not in PADDINGS:
            raise ValueError(f"{model_name}: pad_type must be one of {PADDINGS}, got {self.pad_type!r}")
        for key in ("dim", "style_dim", "mlp_dim", "n_layer", "dis_dim", "dis_n_layer",
                    "dis_num_scales", "densifier_width"):
            if getattr(self, key) < 1:
                raise ValueError(f"{model_name}: {key} must be >= 1, got {getattr(self, key)}")
        if self.n_layer < 2:
            raise ValueError(f"{model_name}: n_layer must be >= 2, got {self.n_layer}")
        check_input_range(self.input_range)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)
