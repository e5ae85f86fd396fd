"""Models of the zoo, their parts and the registries that assemble them.

Parts (encoders, generators, mappings, discriminators, densifiers) are registered with
their own typed options (:mod:`liet.models._registry` says what a new part must provide);
a model's :class:`ModelConfig` is composed of the options of the parts it names;
:func:`register_architecture` registers a model assembled from parts.
"""

# registration: importing these modules fills the registries
from . import baselines, densifier, discriminators, encoders, generators, mappings, zoo  # noqa: F401
from ._registry import (
    DENSIFIERS,
    DISCRIMINATORS,
    ENCODERS,
    GENERATORS,
    MAPPINGS,
    MODELS,
    Registry,
    register_model,
)
from .base import DecompositionModel
from .config import ModelConfig
from .convert import convert_usi3d_state, from_usi3d
from .intrinsic import Architecture, Domain, IntrinsicModel, register_architecture
from .weights import WeightsError, load_model, save_model

__all__ = [
    "Architecture",
    "DecompositionModel",
    "Domain",
    "IntrinsicModel",
    "ModelConfig",
    "Registry",
    "WeightsError",
    "DENSIFIERS",
    "DISCRIMINATORS",
    "ENCODERS",
    "GENERATORS",
    "MAPPINGS",
    "MODELS",
    "convert_usi3d_state",
    "create_model",
    "from_usi3d",
    "input_requirements",
    "list_models",
    "list_parts",
    "load_model",
    "model_config",
    "register_architecture",
    "register_model",
    "save_model",
]


def create_model(name: str, **overrides):
    """Build the registered model ``name`` with config ``overrides``.

    Example:
        >>> import liet
        >>> m = liet.create_model("usi3d", dim=16, style_dim=8)
        >>> m.config["dim"], m.config["style_dim"]
        (16, 8)
    """
    return MODELS.build(name, **overrides)


def model_config(name: str, overrides: dict | None = None):
    """The checked config model ``name`` would be built with, without building it.

    For a model registered with a config hook (every :func:`register_architecture` model) an
    unknown key, a wrong type or a bad value raises ``TypeError`` / ``KeyError`` /
    ``ValueError`` naming the key (``.key``); a model without one gets ``overrides`` back.

    Example:
        >>> model_config("liet", {"dim": 16}).dim
        16
    """
    hook = MODELS.options(name)
    overrides = dict(overrides or {})
    return hook(overrides) if hook is not None else overrides


def input_requirements(name: str, config) -> tuple[int, int]:
    """``(multiple, min_size)`` of model ``name`` with ``config`` (from :func:`model_config`):
    training crops must be multiples of ``multiple`` and at least ``min_size``; ``(1, 1)``
    for a model that declares nothing."""
    hook = MODELS.options(name)
    requirements = getattr(hook, "input_requirements", None)
    return requirements(config) if callable(requirements) else (1, 1)


def list_models(pattern: str = "*") -> list[str]:
    """Registered model names matching the wildcard ``pattern``."""
    return MODELS.list(pattern)


def list_parts() -> dict[str, list[str]]:
    """Registered part names by family."""
    return {r.kind: r.list() for r in (ENCODERS, GENERATORS, DISCRIMINATORS, MAPPINGS, DENSIFIERS)}
