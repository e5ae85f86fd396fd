"""Name -> builder registries for the parts and models of the zoo (timm-style).

Every swappable part family has its own :class:`Registry`:

- ``ENCODERS``: content and style encoders (``E^c_X``, ``E^p_X``),
- ``GENERATORS``: decoders ``G_X`` (content code + style code -> image),
- ``DISCRIMINATORS``: ``D_X``,
- ``MAPPINGS``: style mappings (``f_I``, ``f_L``) and USI3D's inverse mapping,
- ``MODELS``: whole models (``usi3d``, ``iid_li``, ``liet``, classic baselines).

Unlike timm, registering a name twice is an error, and an unknown name raises an
error that lists the valid names.

Example:
    >>> from liet.models._registry import Registry
    >>> blocks = Registry("block")
    >>> @blocks.register
    ... def tiny(width: int = 2):
    ...     return ("tiny", width)
    >>> blocks.build("tiny", width=3)
    ('tiny', 3)
    >>> blocks.list("ti*")
    ['tiny']
"""

from __future__ import annotations

import fnmatch
from collections.abc import Callable
from typing import Any

__all__ = [
    "Registry",
    "ENCODERS",
    "GENERATORS",
    "DISCRIMINATORS",
    "MAPPINGS",
    "MODELS",
    "register_model",
]


class Registry:
    """A mapping from names to builder callables.

    Args:
        kind: what the registry holds ("encoder", "model", ...), used in messages.
    """

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._builders: dict[str, Callable[..., Any]] = {}

    def register(
        self, fn: Callable[..., Any] | None = None, *, name: str | None = None
    ) -> Callable[..., Any]:
        """Register ``fn`` under ``name`` (default: its ``__name__``); usable as a decorator."""

        def _add(f: Callable[..., Any]) -> Callable[..., Any]:
            key = name or f.__name__
            if key in self._builders:
                raise ValueError(
                    f"{self.kind} {key!r} is already registered (by "
                    f"{self._builders[key].__module__}); names must be unique"
                )
            self._builders[key] = f
            return f

        return _add(fn) if fn is not None else _add

    def get(self, name: str) -> Callable[..., Any]:
        """The builder registered as ``name``; ``KeyError`` listing valid names otherwise."""
        try:
            return self._builders[name]
        except KeyError:
            valid = ", ".join(sorted(self._builders)) or "(none)"
            raise KeyError(f"unknown {self.kind} {name!r}; valid names: {valid}") from None

    def build(self, name: str, **kwargs: Any) -> Any:
        """Call the builder registered as ``name`` with ``kwargs``."""
        return self.get(name)(**kwargs)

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
MODELS = Registry("model")


def register_model(fn: Callable[..., Any] | None = None, *, name: str | None = None):
    """Decorator registering a model entry point in ``MODELS`` (see :func:`liet.create_model`).

    The entry point takes keyword overrides and returns an ``nn.Module`` that has
    ``decompose(image, lidar=None, mask=None) -> (albedo, shade)``.
    """
    return MODELS.register(fn, name=name)
