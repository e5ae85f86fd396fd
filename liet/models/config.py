"""The config of an :class:`~liet.models.IntrinsicModel`, composed of its parts' options.

A model config names the part that fills each *slot* (``content_encoder``,
``style_encoder``, ``generator``, ``discriminator``, ``mapping``, ``merger``,
``densifier``; see ``liet.models.list_parts``) and holds the keys of those parts'
options (each part declares its own, see :mod:`liet.models._registry`), plus

- the interface sizes every encoder and generator of a model agrees on: ``dim`` (the
  content code has ``dim * 2**n_downsample`` channels), ``style_dim`` (the length of a
  style code) and ``n_downsample`` (the content code is ``2**n_downsample`` times smaller
  than the image);
- ``input_range``: ``"signed"`` (networks see ``x * 2 - 1``) or ``"unit"`` (a converted
  USI3D checkpoint).

With the default parts the keys are the USI3D reference's (``dim``, ``style_dim``,
``mlp_dim``, ``n_layer``, ``n_res``, ``n_downsample``, ``activ``, ``pad_type``; the
discriminator's with a ``dis_`` prefix) and the defaults are its real-image (IIW)
configuration. A key is checked against the parts chosen: an unknown key, a key of the
wrong type or a bad value is an error naming the key.

Example:
    >>> cfg = ModelConfig.from_overrides("usi3d", {"dim": 16})
    >>> cfg.dim, cfg.mlp_dim, cfg.part_options("discriminator")
    (16, 256, MultiScaleOptions(dis_dim=64, dis_n_layer=4, dis_num_scales=3, dis_norm='none', dis_activ='lrelu', dis_pad_type='reflect'))
    >>> ModelConfig.from_overrides("usi3d", {"stlye_dim": 8})
    Traceback (most recent call last):
    ...
    TypeError: usi3d: unknown config key 'stlye_dim' (did you mean 'style_dim'?); valid keys: dim, style_dim, n_downsample, content_encoder, style_encoder, generator, discriminator, mapping, merger, densifier, input_range, n_res, activ, pad_type, style_n_downsample, mlp_dim, dis_dim, dis_n_layer, dis_num_scales, dis_norm, dis_activ, dis_pad_type, n_layer, densifier_width
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from liet._typecheck import ValueTypeError, fit_value, type_name

from ._registry import DENSIFIERS, DISCRIMINATORS, ENCODERS, GENERATORS, MAPPINGS, Registry
from ._value_range import INPUT_RANGES

__all__ = ["SLOTS", "ModelConfig", "check_choice", "check_min", "config_error", "unused_part_options"]

#: slot -> (registry, default part), in the order parts are built and keys are composed.
SLOTS: dict[str, tuple[Registry, str]] = {
    "content_encoder": (ENCODERS, "munit_content"),
    "style_encoder": (ENCODERS, "munit_style"),
    "generator": (GENERATORS, "adain_decoder"),
    "discriminator": (DISCRIMINATORS, "multiscale"),
    "mapping": (MAPPINGS, "mlp_mapping"),
    "merger": (MAPPINGS, "mlp_merger"),
    "densifier": (DENSIFIERS, "unet"),
}


def config_error(cls: type[Exception], key: str | None, detail: str, model: str = "",
                 valid: list[str] | None = None) -> Exception:
    """An exception ``cls("<model>: <detail>")`` carrying ``key``, ``detail`` and, for an
    unknown key, ``valid`` (the valid keys), so callers can re-phrase it."""
    err = cls(f"{model}: {detail}" if model else detail)
    err.key, err.detail, err.valid = key, detail, valid  # type: ignore[attr-defined]
    return err


def check_choice(options: Any, key: str, choices: Iterable[str]) -> None:
    """``ValueError`` naming ``key`` unless ``options.<key>`` is one of ``choices``."""
    value, choices = getattr(options, key), tuple(choices)
    if value not in choices:
        raise config_error(ValueError, key, f"{key} must be one of {choices}, got {value!r}")


def check_min(options: Any, key: str, minimum: int) -> None:
    """``ValueError`` naming ``key`` unless ``options.<key> >= minimum``."""
    value = getattr(options, key)
    if value < minimum:
        raise config_error(ValueError, key, f"{key} must be >= {minimum}, got {value}")


def _type_article(tp: Any) -> str:
    name = type_name(tp)
    return f"an {name}" if name in ("int",) else f"a {name}" if name.isidentifier() else name


@dataclass
class ModelConfig:
    """Base of every composed model config (see the module docstring).

    Use :meth:`from_overrides`; ``ModelConfig()`` alone has no part options. The fields
    below are in every config; the parts' options add the rest.

    Attributes:
        dim: width of the encoders' first convolution (content code: dim * 2**n_downsample).
        style_dim: length of a style code.
        n_downsample: the content code is 2**n_downsample times smaller than the image.
        content_encoder, style_encoder, generator, discriminator, mapping, merger, densifier:
            registry names of the parts (``liet.models.list_parts``); a slot the model's
            architecture does not have (LIET's merger, USI3D's densifier) is not built.
        input_range: "signed" (networks see x * 2 - 1) or "unit" (USI3D reference).
    """

    dim: int = 64
    style_dim: int = 32
    n_downsample: int = 2
    content_encoder: str = "munit_content"
    style_encoder: str = "munit_style"
    generator: str = "adain_decoder"
    discriminator: str = "multiscale"
    mapping: str = "mlp_mapping"
    merger: str = "mlp_merger"
    densifier: str = "unet"
    input_range: str = "signed"

    @classmethod
    def from_overrides(cls, model_name: str, overrides: Mapping[str, Any]) -> ModelConfig:
        """The config of the parts ``overrides`` names (default parts otherwise), defaults
        updated by ``overrides``.

        Raises:
            TypeError: an unknown key (listing the valid ones) or a value of the wrong type.
            KeyError: a slot naming an unregistered part (listing the registered ones).
            ValueError: a value a part rejects.
            Each error carries ``.key`` (the key) and ``.detail`` (the message without the
            model name).
        """
        overrides = dict(overrides)
        parts = []
        for slot, (registry, default) in SLOTS.items():
            part = overrides.get(slot, default)
            if not isinstance(part, str):
                raise config_error(TypeError, slot, f"config key {slot!r} must be a str (a "
                                   f"registered {registry.kind}), got {part!r}", model_name)
            if part not in registry:
                raise config_error(KeyError, slot, f"{slot}: unknown {registry.kind} {part!r}; "
                                   f"valid names: {', '.join(registry.list())}", model_name)
            parts.append((slot, part, registry.options(part)))
        schema = _compose(tuple(parts))
        hints = typing.get_type_hints(schema)
        valid = [f.name for f in dataclasses.fields(schema)]
        for key, value in overrides.items():
            if key not in hints:
                close = difflib.get_close_matches(str(key), valid, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise config_error(TypeError, key, f"unknown config key {key!r}{hint}; valid "
                                   f"keys: {', '.join(valid)}", model_name, valid)
            try:
                overrides[key] = fit_value(value, hints[key])
            except ValueTypeError:
                raise config_error(TypeError, key, f"config key {key!r} must be "
                                   f"{_type_article(hints[key])}, got {value!r}",
                                   model_name) from None
        cfg = schema(**overrides)
        cfg.validate(model_name)
        return cfg

    def part_options(self, slot: str) -> Any:
        """The options instance of the part in ``slot``."""
        registry = SLOTS[slot][0]
        return registry.make_options(getattr(self, slot), self.to_dict())

    def validate(self, model_name: str = "model") -> None:
        """Check the interface sizes, the value range and every part's own options."""
        if self.input_range not in INPUT_RANGES:
            raise config_error(ValueError, "input_range", f"input_range must be one of "
                               f"{INPUT_RANGES}, got {self.input_range!r}", model_name)
        for key in ("dim", "style_dim"):
            if getattr(self, key) < 1:
                raise config_error(ValueError, key, f"{key} must be >= 1, got "
                                   f"{getattr(self, key)}", model_name)
        if self.n_downsample < 0:
            raise config_error(ValueError, "n_downsample", f"n_downsample must be >= 0, got "
                               f"{self.n_downsample}", model_name)
        for slot in SLOTS:
            check = getattr(self.part_options(slot), "validate", None)
            if callable(check):
                try:
                    check()
                except ValueError as e:
                    raise config_error(ValueError, getattr(e, "key", slot),
                                       getattr(e, "detail", str(e)), model_name) from None

    def input_requirements(self, slots: Iterable[str]) -> tuple[int, int]:
        """``(multiple, min_size)`` of the parts in ``slots``: image sides must be a multiple
        of ``multiple`` (``2**n_downsample`` and each part's ``size_multiple()``); training
        crops must be at least ``min_size`` (each part's ``min_size()``)."""
        multiple, minimum = 2**self.n_downsample, 1
        for slot in slots:
            opts = self.part_options(slot)
            if callable(getattr(opts, "size_multiple", None)):
                multiple = math.lcm(multiple, int(opts.size_multiple()))
            if callable(getattr(opts, "min_size", None)):
                minimum = max(minimum, int(opts.min_size()))
        return multiple, minimum

    def to_dict(self) -> dict[str, Any]:
        """Every key and value (JSON-able: what a checkpoint stores)."""
        return dataclasses.asdict(self)


def unused_part_options(overrides: Mapping[str, Any]) -> dict[str, str]:
    """Keys of ``overrides`` that no selected part declares but another registered part of
    a slot does: ``{key: "<kind> '<part>'"}``. E.g. ``densifier_width`` (an option of
    densifier ``unet``) beside ``densifier="nearest"``: a preset's option of the part a
    command line swapped out, not a typo. Slots naming an unregistered part are skipped
    (:meth:`ModelConfig.from_overrides` reports them).

    Example:
        >>> unused_part_options({"densifier": "nearest", "densifier_width": 8, "dim": 16})
        {'densifier_width': "densifier 'unet'"}
    """
    selected = {slot: overrides.get(slot, default) for slot, (_, default) in SLOTS.items()}
    used = {f.name for f in dataclasses.fields(ModelConfig)}
    for slot, part in selected.items():
        registry = SLOTS[slot][0]
        if isinstance(part, str) and part in registry and registry.options(part) is not None:
            used |= {f.name for f in dataclasses.fields(registry.options(part))}
    out: dict[str, str] = {}
    for key in overrides:
        if key in used:
            continue
        for slot, (registry, _) in SLOTS.items():
            owners = [name for name in registry.list() if name != selected[slot]
                      and registry.options(name) is not None
                      and key in {f.name for f in dataclasses.fields(registry.options(name))}]
            if owners:
                out[key] = f"{registry.kind} {owners[0]!r}"
                break
    return out


@functools.cache
def _compose(parts: tuple[tuple[str, str, Any], ...]) -> type[ModelConfig]:
    """The dataclass of a model config whose slots hold ``parts`` ((slot, part, options)):
    :class:`ModelConfig`'s fields plus every key of the parts' options. A key several parts
    declare is one field (its type must agree; the first declaring slot gives the default)."""
    base_hints = typing.get_type_hints(ModelConfig)
    fields: dict[str, tuple[Any, dataclasses.Field]] = {}
    owner: dict[str, str] = {}
    for slot, part, options in parts:
        registry = SLOTS[slot][0]
        if options is None:
            raise config_error(TypeError, slot, f"{registry.kind} {part!r} was registered "
                               "without options: register it with options=<a dataclass of "
                               "its keys> (see liet.models._registry)")
        hints = typing.get_type_hints(options)
        for f in dataclasses.fields(options):
            tp = hints[f.name]
            known = base_hints.get(f.name, fields.get(f.name, (None,))[0])
            if known is not None:
                if known != tp:
                    raise config_error(TypeError, f.name, f"{registry.kind} {part!r} declares "
                                       f"{f.name!r} as {type_name(tp)}, but it is "
                                       f"{type_name(known)} in {owner.get(f.name, 'ModelConfig')}")
                continue
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise config_error(TypeError, f.name, f"{registry.kind} {part!r}: option "
                                   f"{f.name!r} needs a default")
            default = (dataclasses.field(default=f.default) if f.default is not dataclasses.MISSING
                       else dataclasses.field(default_factory=f.default_factory))
            fields[f.name] = (tp, default)
            owner[f.name] = f"{registry.kind} {part!r}"
    name = "ModelConfig[" + ", ".join(p for _, p, _ in parts) + "]"
    cls = dataclasses.make_dataclass(name, [(k, tp, d) for k, (tp, d) in fields.items()],
                                     bases=(ModelConfig,))
    cls.__module__ = __name__
    cls.__doc__ = f"A model config with the parts { {s: p for s, p, _ in parts} } (see ModelConfig)."
    return cls
