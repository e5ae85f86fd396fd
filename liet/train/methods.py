"""The one list of training methods: each registered once, read by everything else.

A :class:`Method` ties together what training a method takes: the registered model it
trains, its loss config (the ``loss`` section), the objective built from it, its presets
(``recipes/configs/*.yaml``), a description and ``--help`` examples. The recipe machinery
(:mod:`liet.train.recipe`), the recipe scripts, ``liet ls``, the benchmarks and the tests
read this registry; none of them names the methods.

Adding a method takes a model (:func:`liet.models.register_architecture`), an objective
(:class:`~liet.train.objectives.Objective` and its loss config), one
:func:`register_method` call and its presets. It is then trained with
``python -m liet.train <name> --config PRESET [key=value ...]``; a script
``recipes/<name>.py`` like the others gives it the documented form.

Example:
    >>> from liet.train.methods import get_method, list_methods
    >>> list_methods()
    ['iid_li', 'liet', 'usi3d']
    >>> m = get_method("usi3d")
    >>> cfg = m.load_config(overrides=["model.dim=16", "loss.smooth=0"])
    >>> cfg.model.dim, cfg.loss.smooth, type(cfg).__name__
    (16, 0.0, 'USI3DRecipeConfig')
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import liet
from liet.models import MODELS, Registry

from .config import ModelSection, TrainConfig, load_config
from .objectives import (
    IIDLILossConfig,
    IIDLIObjective,
    LIETLossConfig,
    LIETObjective,
    Objective,
    USI3DLossConfig,
    USI3DObjective,
    check_vgg_weights,
)

__all__ = ["METHODS", "Method", "get_method", "list_methods", "recipes_dir", "register_method"]

METHODS = Registry("method", typed_options=False)


def recipes_dir() -> Path | None:
    """The repository's ``recipes/`` folder next to the package (``None`` when liet is
    installed without it, e.g. from a wheel)."""
    path = Path(liet.__file__).resolve().parents[1] / "recipes"
    return path if path.is_dir() else None


@dataclass(frozen=True)
class Method:
    """A training method: one model trained with one objective.

    Attributes:
        name: the method's name (``recipes/<name>.py``, run folders ``<name>-<time>``).
        model: the registered model it trains (``liet.create_model(model, **cfg.model)``);
            it must have a config hook (:func:`liet.models.register_architecture` gives one).
        loss: the dataclass of its ``loss`` section (term weights by name, switches); it
            has ``weights() -> {term: weight}`` and may have ``validate()``.
        objective: builds the objective from a ``loss`` instance.
        description: one line: ``--help``, ``liet ls``.
        presets: role (``"paper"``, ``"quick"``) -> file name in ``recipes/configs/``.
        examples: ``key=value`` overrides valid for this method, shown by ``--help``.
        check_loss: called with the ``loss`` section before anything is built or written;
            raises if the run cannot work (LIET: the VGG weights file).
        benchmark_loss: ``loss`` overrides for the benchmarks (which cannot load
            pretrained weights).
    """

    name: str
    model: str
    loss: type
    objective: Callable[[Any], Objective]
    description: str
    presets: Mapping[str, str] = field(default_factory=dict)
    examples: tuple[str, ...] = ()
    check_loss: Callable[[Any], object] | None = None
    benchmark_loss: Mapping[str, Any] = field(default_factory=dict)

    @cached_property
    def config_class(self) -> type[TrainConfig]:
        """The method's config: :class:`TrainConfig` with ``model`` typed as its model's
        config and its ``loss`` section (``<Name>RecipeConfig``)."""
        section = ModelSection.bind(self.model)
        cls = dataclasses.make_dataclass(
            f"{self.name.replace('_', '').upper()}RecipeConfig",
            [("model", section, field(default_factory=section.default)),
             ("loss", self.loss, field(default_factory=self.loss))],
            bases=(TrainConfig,), namespace={"model_name": self.model})
        cls.__module__ = __name__
        cls.__doc__ = f"The config of method {self.name!r}: the shared training settings, " \
                      f"{self.model}'s model config and {self.loss.__name__}."
        return cls

    def load_config(self, path: str | os.PathLike | None = None,
                    overrides: list[str] | tuple[str, ...] = ()) -> Any:
        """:func:`liet.train.config.load_config` of :attr:`config_class` (``ConfigError``)."""
        return load_config(self.config_class, path, list(overrides))

    def make_objective(self, loss: Any) -> Objective:
        return self.objective(loss)

    @property
    def script(self) -> Path | None:
        """``recipes/<name>.py`` when the repository's recipes folder holds it."""
        root = recipes_dir()
        path = None if root is None else root / f"{self.name}.py"
        return path if path is not None and path.is_file() else None

    def preset_path(self, role: str) -> Path:
        """The preset file of ``role`` (``KeyError`` naming the roles it has)."""
        try:
            file = self.presets[role]
        except KeyError:
            raise KeyError(f"method {self.name!r} has no {role!r} preset; presets: "
                           f"{', '.join(self.presets) or '(none)'}") from None
        root = recipes_dir()
        return (root if root is not None else Path("recipes")) / "configs" / file


def register_method(method: Method) -> Method:
    """Add ``method`` to :data:`METHODS` (a duplicate name is an error); returns it."""
    if method.model not in MODELS:
        raise KeyError(f"method {method.name!r}: unknown model {method.model!r}; registered "
                       f"models: {', '.join(MODELS.list())}")
    if MODELS.options(method.model) is None:
        raise TypeError(f"method {method.name!r}: model {method.model!r} has no config hook "
                        "(register it with liet.models.register_architecture or "
                        "register_model(config=...)), so its config cannot be checked")
    if not dataclasses.is_dataclass(method.loss) or not callable(getattr(method.loss, "weights", None)):
        raise TypeError(f"method {method.name!r}: loss must be a dataclass with weights()")
    METHODS.register(method, name=method.name)
    return method


def get_method(name: str) -> Method:
    """The registered method ``name`` (``KeyError`` listing the registered ones)."""
    return METHODS.get(name)


def list_methods(pattern: str = "*") -> list[str]:
    """Registered method names matching the wildcard ``pattern``."""
    return METHODS.list(pattern)


# --------------------------------------------------------------------------- the methods
register_method(Method(
    name="usi3d", model="usi3d", loss=USI3DLossConfig, objective=USI3DObjective,
    description="Train USI3D (image only).",
    presets={"paper": "usi3d.yaml", "quick": "usi3d_quick.yaml"},
    examples=("iters=10", "loss.smooth=0", "model.dim=16", "data.crop=128"),
))
register_method(Method(
    name="iid_li", model="iid_li", loss=IIDLILossConfig, objective=IIDLIObjective,
    description="Train IID-LI (image + LiDAR intensity, at training and inference).",
    presets={"paper": "iid_li.yaml", "quick": "iid_li_quick.yaml"},
    examples=("iters=10", "loss.ic=0", "loss.holdout=0.3", "model.dim=16", "data.crop=128"),
))
register_method(Method(
    name="liet", model="liet", loss=LIETLossConfig, objective=LIETObjective,
    description="Train LIET (image + LiDAR intensity at training, the image alone at inference).",
    presets={"paper": "liet.yaml", "quick": "liet_quick.yaml"},
    examples=("iters=10", "loss.aa=0", "loss.ilc=false", "model.dim=16", "data.crop=128"),
    check_loss=check_vgg_weights,
    benchmark_loss={"vgg_pretrained": False},
))
