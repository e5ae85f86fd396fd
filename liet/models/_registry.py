"""Name -> builder registries for the parts and models of the zoo (timm-style).

Every swappable part family has its own :class:`Registry`:

- ``ENCODERS``: content and style encoders (``E^c_X``, ``E^p_X``),
- ``GENERATORS``: decoders ``G_X`` (content code + style code -> image),
- ``DISCRIMINATORS``: ``D_X``,
- ``MAPPINGS``: style mappings (``f_I``, ``f_L``) and USI3D's inverse mapping (merger),
- ``DENSIFIERS``: IID-LI's LiDAR intensity densification module,
- ``MODELS``: whole models (``usi3d``, ``iid_li``, ``liet``, classic baselines).

Unlike timm, registering a name twice is an error, and an unknown name raises an
error that lists the valid names.

Writing a part
==============
A part is a builder registered with its own **options**: a dataclass of the keys it reads,
with types and defaults. The model config (:class:`liet.models.ModelConfig`) is composed
of the options of the parts it names, so a part's keys are model config keys
(``liet.create_model("usi3d", content_encoder="my_encoder", my_width=3)``), a misspelt key
is an error, and a new hyperparameter needs no edit outside the part. A key several parts
declare (``dim``, ``activ``, ...) is one value shared by all of them; its type must be the
same everywhere. An options class may define ``validate(self)`` (raise ``ValueError``
naming the key) and ``size_multiple(self) -> int`` / ``min_size(self) -> int`` (what input
sides the part needs, see below).

The builder is called with the part's inputs and the options instance:

=================  =====================================  ==========================================
family             builder                                the module it returns
=================  =====================================  ==========================================
content encoder    ``fn(in_ch: int, opts)``               (B, in_ch, H, W) -> content code
                                                          (B, dim * 2**n_downsample, H / 2**n_downsample,
                                                          W / 2**n_downsample)
style encoder      ``fn(in_ch: int, opts)``               (B, in_ch, H, W) -> style code (B, style_dim, 1, 1)
generator          ``fn(out_ch: int, opts)``              ``(content code, style code)`` -> (B, out_ch, H, W)
                                                          in (-1, 1) (end in tanh)
mapping / merger   ``fn(targets: tuple[str, ...], opts)`` mapping: style (B, style_dim, 1, 1) -> {target:
                                                          (B, style_dim, 1, 1)} in the order of
                                                          ``targets``; merger: ``(style_R, style_S)`` ->
                                                          (B, style_dim, 1, 1)
discriminator      ``fn(in_ch: int, opts)``               (B, in_ch, H, W) -> list of per-scale maps
                                                          (B, 1, h_k, w_k) (raw scores)
densifier          ``fn(opts)``                           ``(lidar, mask, image)`` all in [0, 1] -> dense
                                                          intensity (B, 1, H, W) in (0, 1)
=================  =====================================  ==========================================

Encoders and discriminators see network-space values (``x * 2 - 1``, or [0, 1] for a
converted USI3D checkpoint); ``dim``, ``style_dim`` and ``n_downsample`` are the interface
every encoder and generator of a model agrees on. A model pads its input up to a multiple
of every part's ``size_multiple()`` and trains on crops of at least every part's
``min_size()``. Registering replaces nothing: pick the part by name in the model config.

Example:
    >>> from dataclasses import dataclass
    >>> from liet.models._registry import Registry
    >>> blocks = Registry("block")
    >>> @dataclass
    ... class TinyOptions:
    ...     width: int = 2
    >>> @blocks.register(options=TinyOptions)
    ... def tiny(opts):
    ...     return ("tiny", opts.width)
    >>> blocks.build("tiny", blocks.make_options("tiny", {"width": 3}))
    ('tiny', 3)
    >>> blocks.list("ti*")
    ['tiny']
"""

from __future__ import annotations

import dataclasses
import fnmatch
from collections.abc import Callable, Mapping
from typing import Any

__all__ = [
    "Registry",
    "DENSIFIERS",
    "ENCODERS",
    "GENERATORS",
    "DISCRIMINATORS",
    "MAPPINGS",
    "MODELS",
    "register_model",
]


class Registry:
    """A mapping from names to builder callables, each with optional typed options.

    Args:
        kind: what the registry holds ("encoder", "model", ...), used in messages.
        typed_options: whether ``options`` must be dataclasses (parts) or are free (models).
    """

    def __init__(self, kind: str, typed_options: bool = True) -> None:
        self.kind = kind
        self.typed_options = typed_options
        self._builders: dict[str, Callable[..., Any]] = {}
        self._options: dict[str, Any] = {}

    def register(
        self, fn: Callable[..., Any] | None = None, *, name: str | None = None,
        options: Any = None,
    ) -> Callable[..., Any]:
        """Register ``fn`` under ``name`` (default: its ``__name__``); usable as a decorator.

        Args:
            options: for parts, the dataclass of the keys the builder reads (see the module
                docstring); for models, a function ``overrides -> config`` that checks a
                model config without building the model (see :func:`register_model`).
        """
        if options is not None and self.typed_options and not dataclasses.is_dataclass(options):
            raise TypeError(f"{self.kind} options must be a dataclass, got {options!r}")

        def _add(f: Callable[..., Any]) -> Callable[..., Any]:
            key = name or f.__name__
            if key in self._builders:
                raise ValueError(
                    f"{self.kind} {key!r} is already registered (by "
                    f"{self._builders[key].__module__}); names must be unique"
                )
            self._builders[key] = f
            if options is not None:
                self._options[key] = options
            return f

        return _add(fn) if fn is not None else _add

    def get(self, name: str) -> Callable[..., Any]:
        """The builder registered as ``name``; ``KeyError`` listing valid names otherwise."""
        try:
            return self._builders[name]
        except KeyError:
            valid = ", ".join(sorted(self._builders)) or "(none)"
            raise KeyError(f"unknown {self.kind} {name!r}; valid names: {valid}") from None

    def options(self, name: str) -> Any:
        """What ``name`` was registered with as ``options`` (``None`` if nothing)."""
        self.get(name)
        return self._options.get(name)

    def make_options(self, name: str, values: Mapping[str, Any]) -> Any:
        """The options instance of part ``name`` taken from ``values`` (a model config's keys;
        keys the part does not declare are not used). ``TypeError`` if ``name`` has none."""
        cls = self.options(name)
        if cls is None:
            raise TypeError(f"{self.kind} {name!r} was registered without options")
        return cls(**{f.name: values[f.name] for f in dataclasses.fields(cls)
                      if f.init and f.name in values})

    def build(self, name: str, *args: Any, **kwargs: Any) -> Any:
        """Call the builder registered as ``name`` with ``args`` and ``kwargs``."""
        return self.get(name)(*args, **kwargs)

    def list(self, pattern: str = "*") -> list[str]:
        """Sorted names matching the shell-style wildcard ``pattern``."""
        return sorted(n for n in self._builders if fnmatch.fnmatchcase(n, pattern))

    def __contains__(self, name: object) -> bool:
        return name in self._builders

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, {self.list()})"


ENCODERS = Registry("encoder")
GENERATORS = Registry("generator")
DISCRIMINATORS = Registry("discriminator")
MAPPINGS = Registry("mapping")
DENSIFIERS = Registry("densifier")
MODELS = Registry("model", typed_options=False)


def register_model(fn: Callable[..., Any] | None = None, *, name: str | None = None,
                   config: Callable[[Mapping[str, Any]], Any] | None = None):
    """Decorator registering a model entry point in ``MODELS`` (see :func:`liet.create_model`).

    The entry point takes keyword overrides and returns an ``nn.Module`` that has
    ``decompose(image, lidar=None, mask=None) -> (albedo, shade)``.

    Args:
        config: checks a dict of overrides without building the model and returns the
            complete config (raising ``TypeError`` / ``ValueError`` naming the key); training
            configs use it to reject a bad ``model.*`` key before anything is built.
    """
    return MODELS.register(fn, name=name, options=config)
