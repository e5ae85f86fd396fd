"""Models of the zoo, their parts and the registries that assemble them."""

from . import baselines, discriminators, encoders, generators, mappings, zoo  # noqa: F401  (registration)
from ._registry import (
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
from .intrinsic import Architecture, Domain, IntrinsicModel
from .weights import WeightsError, load_model, save_model

__all__ = [
    "Architecture",
    "DecompositionModel",
    "Domain",
    "IntrinsicModel",
    "ModelConfig",
    "Registry",
    "WeightsError",
    "DISCRIMINATORS",
    "ENCODERS",
    "GENERATORS",
    "MAPPINGS",
    "MODELS",
    "create_model",
    "list_models",
    "list_parts",
    "load_model",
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


def list_models(pattern: str = "*") -> list[str]:
    """Registered model names matching the wildcard ``pattern``."""
    return MODELS.list(pattern)


def list_parts() -> dict[str, list[str]]:
    """Registered part names by family."""
    return {r.kind: r.list() for r in (ENCODERS, GENERATORS, DISCRIMINATORS, MAPPINGS)}
