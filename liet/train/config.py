"""Typed recipe configs: dataclasses, strict YAML and ``key=value`` dotted overrides.

A recipe's config is a tree of dataclasses (:class:`TrainConfig` and the per-method loss
configs in :mod:`liet.train.objectives`). :func:`load_config` builds it from an optional
YAML file and command-line overrides and rejects, naming the dotted key:

- unknown keys (with a "did you mean" hint),
- duplicate keys, in a YAML mapping (a custom loader) or on the command line,
- values of the wrong type (``iters=abc``, ``data.crop=1.5``, ``loss.ilc=3``).

Override values are parsed as YAML scalars (``true``, ``null``, ``1e-4``, ``[1, 2]``).

A training method's config (``liet.train.methods.Method.config_class``) types ``model``
as its model's config (:class:`ModelSection`): ``model.dim=16`` is checked against the
parts the model names when the config loads, and ``data.crop`` against what the model
needs (a multiple of ``2**model.n_downsample``, at least the discriminator's smallest
input). In a bare :class:`TrainConfig` ``model`` is a free-form mapping.

Example:
    >>> cfg = load_config(TrainConfig, overrides=["iters=3", "optim.lr=2e-4", "model.dim=16"])
    >>> cfg.iters, cfg.optim.lr, cfg.model
    (3, 0.0002, {'dim': 16})
    >>> load_config(TrainConfig, overrides=["optim.lrr=1"])
    Traceback (most recent call last):
    ...
    liet.train.config.ConfigError: unknown config key 'optim.lrr' (did you mean 'optim.lr'?); valid keys under 'optim': lr, beta1, beta2, weight_decay, lr_step, lr_gamma, fused
"""

from __future__ import annotations

import dataclasses
import difflib
import os
import sys
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal, TypeVar

import yaml

from liet._typecheck import ValueTypeError, describe, fit_value
from liet.models import input_requirements, model_config
from liet.models.config import unused_part_options

from .checkpoint import atomic_write_text

__all__ = [
    "ConfigError",
    "DataConfig",
    "ModelSection",
    "OptimConfig",
    "TrainConfig",
    "config_to_dict",
    "dump_config",
    "load_config",
    "load_yaml",
    "model_overrides",
    "parse_overrides",
]

T = TypeVar("T")


class ConfigError(ValueError):
    """A config file or override that does not fit the recipe's typed config."""


# --------------------------------------------------------------------------- common sections
@dataclass
class DataConfig:
    """Where the training data comes from and how it is cut.

    Attributes:
        root: paired dataset root in the layout of docs/data.md; ``None``: the embedded
            synthetic dataset (generated once by ``liet.data.ensure_synthetic_dataset``).
        lidar: the LiDAR sensor mode of the embedded synthetic dataset (``root=None``):
            ``intensity`` (raw returns with range and incidence falloff, the default),
            ``reflectivity`` (calibrated near-infrared reflectance) or ``ideal`` (the gray
            visible albedo at the LiDAR points: a control, not a sensor); docs/data.md.
            Ignored when ``root`` is given.
        domains: the unpaired albedo and shade samples: a folder holding ``albedo/`` and
            ``shade/``, or FSVG's layout (``liet.data.domain_dataset``); ``None``:
            ``<root>/domains`` (where the synthetic set keeps them).
        train_split, test_split: split names (``splits/<name>.txt``).
        crop: side of the random square crops: a multiple of what the model needs
            (``2**model.n_downsample``; 4 for the default models) and at least its
            discriminator's smallest input (64 for the default 3-scale one).
        flip: random horizontal flips.
        batch_size: samples per step and process (the paper: 1).
        num_workers: DataLoader worker processes per training process.
    """

    root: str | None = None
    lidar: Literal["intensity", "reflectivity", "ideal"] = "intensity"
    domains: str | None = None
    train_split: str = "train"
    test_split: str = "test"
    crop: int = 256
    flip: bool = True
    batch_size: int = 1
    num_workers: int = 0


@dataclass
class OptimConfig:
    """Adam for the generator and the discriminator side (the reference's settings).

    ``weight_decay`` is Adam's L2 term (``torch.optim.Adam(weight_decay=...)``), not AdamW.
    The learning rate is multiplied by ``lr_gamma`` every ``lr_step`` iterations (StepLR).
    ``fused``: torch's fused Adam kernel (the same update up to float rounding; on this
    project's 2-core CPU a step over USI3D's 62M parameters takes 0.048 s instead of
    0.185 s); ``False`` uses torch's default implementation.
    """

    lr: float = 1e-4
    beta1: float = 0.5
    beta2: float = 0.999
    weight_decay: float = 1e-4
    lr_step: int = 100_000
    lr_gamma: float = 0.5
    fused: bool = True


@dataclass
class TrainConfig:
    """What every training recipe shares; a recipe subclasses it to add its ``loss``.

    Attributes:
        iters: total training iterations (one discriminator + one generator step each).
        max_train_minutes: stop (checkpointing, logging and evaluating as at the last
            iteration) once this much wall time has been spent training; ``None``: no limit.
        seed: seeds model init, data order, augmentation and the objectives' noise.
        device: ``auto`` (CUDA when available), ``cpu``, ``cuda`` or ``cuda:N``; under
            torchrun each process takes ``cuda:LOCAL_RANK``.
        precision: ``fp32`` or ``bf16`` (autocast of the forward passes; weights stay fp32),
            or ``auto``: bf16 where the device computes it natively, else fp32
            (:func:`liet.runtime.resolve_precision`; the run's first log line says which).
        channels_last: keep weights and activations in channels-last memory format.
        deterministic: ``torch.use_deterministic_algorithms`` and no cuDNN benchmarking.
        threads: CPU threads for torch (``torch.set_num_threads``); 0 keeps torch's default.
        compile: ``torch.compile`` the model's networks for training
            (:mod:`liet.train.compile`; falls back to eager with a notice where it cannot).
        out_dir: parent of the run directories ``<out_dir>/<recipe>-<timestamp>``.
        run_dir: write the run exactly here instead (``out_dir`` is then unused).
        resume: ``None`` (new run), ``auto`` (newest run in ``out_dir`` that has a resume
            file, else a new run) or the path of a run directory / resume file.
        log_every, image_every, eval_every, save_every: intervals in iterations (0 = never;
            the final iteration always logs and saves).
        tensorboard: also write TensorBoard events (needs the ``tensorboard`` extra).
        progress: show a tqdm progress bar (rank 0 only).
        check_sync: after training, each process writes a checksum of its parameters
            (``param_checksum.rank<r>.txt`` in the run dir) and rank 0 checks they agree.
        model: the model's config: in a method's config its typed, checked
            :class:`~liet.models.ModelConfig` (see :class:`ModelSection`); in a bare
            ``TrainConfig`` keyword overrides for ``liet.create_model``.
        data, optim: see :class:`DataConfig`, :class:`OptimConfig`.
    """

    #: the registered model a method's config trains (``None``: a bare TrainConfig)
    model_name: ClassVar[str | None] = None

    iters: int = 1_000_000
    max_train_minutes: float | None = None
    seed: int = 0
    device: str = "auto"
    precision: Literal["auto", "fp32", "bf16"] = "fp32"
    channels_last: bool = False
    deterministic: bool = False
    threads: int = 0
    compile: bool = False
    out_dir: str = "runs"
    run_dir: str | None = None
    resume: str | None = None
    log_every: int = 10
    image_every: int = 5000
    eval_every: int = 50_000
    save_every: int = 5000
    tensorboard: bool = False
    progress: bool = True
    check_sync: bool = False
    model: dict[str, Any] = field(default_factory=dict)
    data: DataConfig = field(default_factory=DataConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)

    def validate(self) -> None:
        """Checks that need more than one value's type; raises :class:`ConfigError`."""
        if self.max_train_minutes is not None and self.max_train_minutes <= 0:
            raise ConfigError(f"max_train_minutes: must be > 0 or null, got {self.max_train_minutes}")
        if self.threads < 0:
            raise ConfigError(f"threads: must be >= 0 (0 = torch's default), got {self.threads}")
        if self.iters < 1:
            raise ConfigError(f"iters: must be >= 1, got {self.iters}")
        for key in ("log_every", "image_every", "eval_every", "save_every"):
            if getattr(self, key) < 0:
                raise ConfigError(f"{key}: must be >= 0 (0 = never), got {getattr(self, key)}")
        d = self.data
        if d.crop < 1:
            raise ConfigError(f"data.crop: must be >= 1, got {d.crop}")
        if self.model_name is not None:
            multiple, minimum = input_requirements(self.model_name, self.model)
            if d.crop % multiple or d.crop < minimum:
                raise ConfigError(
                    f"data.crop: {self.model_name} with these model.* settings needs crops "
                    f"that are multiples of {multiple} (2**model.n_downsample and its parts') "
                    f"and at least {minimum} (its discriminator's smallest input), got {d.crop}")
        if d.batch_size < 1:
            raise ConfigError(f"data.batch_size: must be >= 1, got {d.batch_size}")
        if d.num_workers < 0:
            raise ConfigError(f"data.num_workers: must be >= 0, got {d.num_workers}")
        dev = self.device
        if not (dev in ("auto", "cpu", "cuda") or (dev.startswith("cuda:") and dev[5:].isdigit())):
            raise ConfigError(f"device: must be auto, cpu, cuda or cuda:N, got {dev!r}")
        o = self.optim
        if o.lr <= 0 or o.lr_step < 1 or not 0 < o.lr_gamma <= 1:
            raise ConfigError("optim: need lr > 0, lr_step >= 1 and 0 < lr_gamma <= 1")
        for key in ("beta1", "beta2"):
            if not 0 <= getattr(o, key) < 1:
                raise ConfigError(f"optim.{key}: must be in [0, 1), got {getattr(o, key)}")
        loss = getattr(self, "loss", None)
        if dataclasses.is_dataclass(loss):
            weights = getattr(loss, "weights", None)
            for name, w in (weights() if callable(weights) else {}).items():
                if not (w >= 0 and w != float("inf")):
                    raise ConfigError(f"loss.{name}: a weight must be finite and >= 0, got {w}")
            check = getattr(loss, "validate", None)
            if callable(check):
                try:
                    check()
                except ValueError as e:
                    raise ConfigError(str(e)) from e


# --------------------------------------------------------------------------- model section
class ModelSection:
    """The ``model`` section of a method's config: its model's checked config.

    ``ModelSection.bind("liet")`` is the annotation a method's config class gives ``model``;
    the loader hands the section's mapping to :meth:`from_config`, which checks it with
    :func:`liet.models.model_config` against the parts it names and returns the model's
    :class:`~liet.models.ModelConfig` (errors name ``model.<key>``). An option of a
    registered part the section does not select (a preset's ``densifier_width`` after
    ``model.densifier=nearest`` on the command line) is dropped with a notice on stderr
    (:func:`liet.models.config.unused_part_options`); any other unknown key is an error.
    """

    model: ClassVar[str]

    @classmethod
    def bind(cls, model: str) -> type[ModelSection]:
        """The section type of registered model ``model``."""
        return type(f"ModelSection[{model}]", (cls,), {"model": model})

    @classmethod
    def default(cls) -> Any:
        """The model's default config."""
        return model_config(cls.model, {})

    @classmethod
    def from_config(cls, value: Any, key: str) -> Any:
        """The checked config of ``value`` (a mapping of model keys); :class:`ConfigError`."""
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a mapping (section), got {describe(value)}")
        unused = unused_part_options(value)
        for sub, owner in unused.items():
            print(f"[liet] notice: {key}.{sub} is an option of {owner}, which this config does "
                  "not use: ignored", file=sys.stderr)
        value = {k: v for k, v in value.items() if k not in unused}
        try:
            return model_config(cls.model, value)
        except (TypeError, ValueError, KeyError) as e:
            sub = getattr(e, "key", None)
            if sub is None:
                raise ConfigError(f"{key}: {e.args[0] if e.args else e}") from None
            valid = getattr(e, "valid", None)
            if valid is not None:  # an unknown key: phrase it as the loader does
                close = difflib.get_close_matches(str(sub), valid, n=1)
                hint = f" (did you mean '{key}.{close[0]}'?)" if close else ""
                raise ConfigError(f"unknown config key '{key}.{sub}'{hint}; valid keys under "
                                  f"'{key}': {', '.join(valid)}") from None
            raise ConfigError(f"{key}.{sub}: {getattr(e, 'detail', e)}") from None


def model_overrides(model: Any) -> dict[str, Any]:
    """The ``liet.create_model`` keywords of a config's ``model`` (a ModelConfig or a dict)."""
    return model.to_dict() if hasattr(model, "to_dict") else dict(model)


# --------------------------------------------------------------------------- YAML
class _UniqueKeyLoader(yaml.SafeLoader):
    """A safe YAML loader that rejects duplicate keys in a mapping (PyYAML keeps the last)."""


def _construct_unique_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False):
    loader.flatten_mapping(node)
    seen: dict[Any, yaml.Node] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        if key in seen:
            first = seen[key].start_mark
            raise ConfigError(
                f"duplicate config key {key!r} in {key_node.start_mark.name} line "
                f"{key_node.start_mark.line + 1} (first at line {first.line + 1})"
            )
        seen[key] = key_node
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping
)


def load_yaml(path: str | os.PathLike) -> dict[str, Any]:
    """Read a YAML mapping, rejecting duplicate keys; an empty file is ``{}``."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    with path.open(encoding="utf-8") as f:
        try:
            data = yaml.load(f, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
        except yaml.YAMLError as e:
            raise ConfigError(f"{path}: invalid YAML: {e}") from e
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping, got {type(data).__name__}")
    return data


def _parse_value(text: str) -> Any:
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506
    except yaml.YAMLError:
        return text


def parse_overrides(overrides: list[str]) -> dict[str, Any]:
    """``["a.b=1", "c=x"]`` -> ``{"a.b": 1, "c": "x"}``; a repeated key is an error."""
    out: dict[str, Any] = {}
    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key or any(not part for part in key.split(".")):
            raise ConfigError(f"override {item!r} is not of the form key=value (e.g. iters=10)")
        if key in out:
            raise ConfigError(f"duplicate config key {key!r} on the command line")
        out[key] = _parse_value(text)
    keys = sorted(out)
    for a, b in zip(keys, keys[1:]):
        if b.startswith(a + "."):
            raise ConfigError(f"conflicting overrides {a!r} and {b!r}")
    return out


def _set_dotted(tree: dict[str, Any], key: str, value: Any) -> None:
    node = tree
    parts = key.split(".")
    for i, part in enumerate(parts[:-1]):
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        elif not isinstance(child, dict):
            raise ConfigError(f"{'.'.join(parts[: i + 1])}: is not a section, cannot set {key!r}")
        node = child
    node[parts[-1]] = value


# --------------------------------------------------------------------------- typing
def _convert(value: Any, tp: Any, key: str) -> Any:
    """Check ``value`` against the annotation ``tp``; return it (ints widen to float).
    Sections (the model section, dataclasses, mappings) are built here, values are checked
    by :func:`liet._typecheck.fit_value`."""
    if isinstance(tp, type) and issubclass(tp, ModelSection):
        return tp.from_config(value, key)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a mapping (section), got {describe(value)}")
        return _build(tp, value, key)
    if typing.get_origin(tp) is dict or tp is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a mapping, got {describe(value)}")
        return dict(value)
    try:
        return fit_value(value, tp, float_strings=True)  # YAML 1.1 reads "1e-4" as a string
    except ValueTypeError as e:
        sep = "" if str(e).startswith("[") else ": "
        raise ConfigError(f"{key}{sep}{e}") from None


def _build(cls: type[T], data: dict[str, Any], prefix: str = "") -> T:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else str(name)
        if name not in fields:
            close = difflib.get_close_matches(str(name), list(fields), n=1)
            hint = f" (did you mean {(prefix + '.' if prefix else '') + close[0]!r}?)" if close else ""
            raise ConfigError(
                f"unknown config key {key!r}{hint}; valid keys under "
                f"{repr(prefix) if prefix else 'the top level'}: {', '.join(fields)}"
            )
        tp = hints[name]
        if isinstance(tp, type) and issubclass(tp, ModelSection):
            kwargs[name] = tp.from_config(value, key)
        elif dataclasses.is_dataclass(tp) and isinstance(value, dict):
            kwargs[name] = _build(tp, value, key)
        else:
            kwargs[name] = _convert(value, tp, key)
    return cls(**kwargs)


def load_config(
    cls: type[T], path: str | os.PathLike | None = None, overrides: list[str] | None = None
) -> T:
    """Build a ``cls`` config from the YAML file ``path`` and ``key=value`` ``overrides``.

    Keys absent from both keep the dataclass defaults. Raises :class:`ConfigError`
    naming the key for unknown or duplicate keys and wrong types; runs the config's
    ``validate()`` when it has one.
    """
    tree = load_yaml(path) if path is not None else {}
    for key, value in parse_overrides(list(overrides or [])).items():
        _set_dotted(tree, key, value)
    cfg = _build(cls, tree)
    validate = getattr(cfg, "validate", None)
    if callable(validate):
        validate()
    return cfg


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """The config as plain nested dicts (YAML/JSON-able)."""
    def clean(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v

    return clean(dataclasses.asdict(cfg))


def dump_config(cfg: Any, path: str | os.PathLike, header: str = "") -> None:
    """Write ``cfg`` as YAML to ``path`` (atomically); ``header`` lines become comments."""
    text = "".join(f"# {line}\n" for line in header.splitlines())
    text += yaml.safe_dump(config_to_dict(cfg), sort_keys=False)
    atomic_write_text(path, text)
