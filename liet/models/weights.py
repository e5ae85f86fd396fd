"""Model weights as safetensors files that know which model they belong to.

The file's metadata holds ``liet_architecture`` (the registry name), ``liet_config``
(the full config as JSON) and ``liet_version``, so :func:`load_model` rebuilds the
right model from the file alone. Tensors that share storage (tied weights) are stored
once; the metadata key ``liet_aliases`` maps each other name to the stored one.
Weights are never unpickled.

Example:
    >>> import liet, tempfile, os
    >>> model = liet.create_model("usi3d", dim=8, style_dim=4, mlp_dim=16, n_layer=3)
    >>> path = os.path.join(tempfile.mkdtemp(), "usi3d.safetensors")
    >>> liet.save_model(model, path)
    >>> liet.load_model(path).config == model.config
    True
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import torch
from safetensors import safe_open
from safetensors.torch import save_file
from torch import nn

from liet import __version__

from ._registry import MODELS

__all__ = ["save_model", "load_model", "read_metadata", "WeightsError"]


class WeightsError(ValueError):
    """A weights file that is not what :func:`load_model` expects."""


def _strip_prefixes(key: str) -> str:
    for prefix in ("module.", "_orig_mod."):
        while key.startswith(prefix):
            key = key[len(prefix):]
    return key


def save_model(model: nn.Module, path: str | os.PathLike, metadata: dict[str, str] | None = None) -> None:
    """Write ``model``'s weights, registry name and config to ``path`` (atomically).

    Args:
        model: a zoo model (has ``config`` with a ``"name"`` key).
        path: destination ``.safetensors`` file.
        metadata: extra string metadata to store.
    """
    config = getattr(model, "config", None)
    if not isinstance(config, dict) or "name" not in config:
        raise TypeError(f"save_model needs a liet model with a config dict, got {type(model).__name__}")
    tensors: dict[str, torch.Tensor] = {}
    aliases: dict[str, str] = {}
    seen: dict[tuple, str] = {}
    for key, t in model.state_dict().items():
        key = _strip_prefixes(key)
        ident = (t.untyped_storage().data_ptr(), t.storage_offset(), tuple(t.shape), t.stride(), t.dtype)
        if t.numel() and ident in seen:
            aliases[key] = seen[ident]
            continue
        seen[ident] = key
        tensors[key] = t.detach().contiguous().cpu().clone()
    meta = {
        "liet_architecture": config["name"],
        "liet_config": json.dumps({k: v for k, v in config.items() if k != "name"}, sort_keys=True),
        "liet_version": __version__,
        "liet_aliases": json.dumps(aliases, sort_keys=True),
        **(metadata or {}),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        save_file(tensors, str(tmp), metadata=meta)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def read_metadata(path: str | os.PathLike) -> dict[str, str]:
    """The string metadata of a safetensors file; :class:`WeightsError` if it is not one."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no weights file at {path}")
    try:
        with safe_open(str(path), framework="pt") as f:
            return dict(f.metadata() or {})
    except Exception as e:  # safetensors raises its own error types
        raise WeightsError(f"{path} is not a readable safetensors file ({e})") from e


def load_model(path: str | os.PathLike, map_location: str | torch.device = "cpu",
               strict: bool = True) -> nn.Module:
    """Rebuild the model saved in ``path`` by :func:`save_model` and load its weights.

    Args:
        path: a ``.safetensors`` file written by :func:`save_model`.
        map_location: device to put the model on. The model takes the file's floating
            dtype when all its tensors share one (a float64 checkpoint loads as float64).
        strict: require the file's keys to match the model's exactly.

    Raises:
        WeightsError: not a safetensors file, no liet metadata, unknown architecture,
            missing/unexpected keys, or a shape mismatch (naming the key and both shapes).
    """
    path = Path(path)
    meta = read_metadata(path)
    if "liet_architecture" not in meta or "liet_config" not in meta:
        raise WeightsError(
            f"{path} has no liet metadata (liet_architecture / liet_config): it was not "
            "written by liet.save_model; for USI3D checkpoints use liet.models.from_usi3d (liet convert-usi3d)"
        )
    name = meta["liet_architecture"]
    if name not in MODELS:
        raise WeightsError(f"{path}: unknown architecture {name!r}; registered models: "
                           f"{', '.join(MODELS.list())}")
    try:
        config: dict[str, Any] = json.loads(meta["liet_config"])
        aliases: dict[str, str] = json.loads(meta.get("liet_aliases", "{}"))
    except json.JSONDecodeError as e:
        raise WeightsError(f"{path}: corrupt liet metadata ({e})") from e
    model = MODELS.build(name, **config)
    state: dict[str, torch.Tensor] = {}
    with safe_open(str(path), framework="pt", device="cpu") as f:
        stored = set(f.keys())
        float_dtypes = {f.get_slice(k).get_dtype() for k in stored}
        stored_dtype = {"F64": torch.float64, "F16": torch.float16, "BF16": torch.bfloat16}
        if len(float_dtypes) == 1 and next(iter(float_dtypes)) in stored_dtype:
            model = model.to(stored_dtype[next(iter(float_dtypes))])  # keep the saved precision
        expected = model.state_dict()
        unexpected = stored - set(expected)
        missing = [k for k in expected if k not in stored and aliases.get(k) not in stored]
        if strict and (missing or unexpected):
            raise WeightsError(
                f"{path}: keys do not match {name}: missing {sorted(missing)[:10]}, "
                f"unexpected {sorted(unexpected)[:10]}"
            )
        for key, ref in expected.items():
            src = key if key in stored else aliases.get(key)
            if src not in stored:
                continue
            t = f.get_tensor(src)
            if tuple(t.shape) != tuple(ref.shape):
                raise WeightsError(
                    f"{path}: shape mismatch for {key!r}: file has {tuple(t.shape)}, "
                    f"model {name} expects {tuple(ref.shape)}"
                )
            state[key] = t.to(ref.dtype)
    model.load_state_dict(state, strict=strict)
    return model.to(map_location)
