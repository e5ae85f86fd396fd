"""Import released USI3D checkpoints (DreamtaleCore/USI3D) as liet ``usi3d`` models.

The reference saves ``gen_%08d.pt`` = ``{'i', 'r', 's', 'fs', 'fm'}`` (the image, albedo
and shade generators, the style mapping f_I and its inverse) and ``dis_%08d.pt`` =
``{'r', 's'}``. :func:`from_usi3d` renames their keys to liet's, infers the sizes from
the tensor shapes, and records the reference's value convention (its networks see
[0, 1] images: ``input_range="unit"``), so ``decompose`` reproduces the reference's
computation and returns ``(tanh + 1) / 2``.

Example (paths of a released checkpoint; ``liet convert-usi3d`` does the same)::

    model = liet.models.from_usi3d("gen_00300000.pt", "dis_00300000.pt")
    liet.save_model(model, "usi3d_iiw.safetensors")
"""

from __future__ import annotations

import os
import pickle
import re
import warnings
from collections.abc import Mapping
from pathlib import Path

import torch

from ._registry import MODELS
from .intrinsic import IntrinsicModel
from .weights import WeightsError, _strip_prefixes

__all__ = ["from_usi3d", "convert_usi3d_state"]

_GEN_PARTS = {"i": "I", "r": "R", "s": "S"}
_DIS_PARTS = {"r": "R", "s": "S"}


def _label(obj: object, what: str) -> str:
    """How errors name a checkpoint: its path, or "USI3D <what> checkpoint"."""
    return str(obj) if isinstance(obj, (str, os.PathLike)) else f"USI3D {what} checkpoint"


def _load(obj: Mapping | str | os.PathLike, what: str,
          parts: tuple[str, ...]) -> dict[str, dict[str, torch.Tensor]]:
    """The state dicts ``parts`` of a reference checkpoint (or its path), prefixes stripped.

    Raises:
        FileNotFoundError: no such file.
        WeightsError: not a torch file, or not a dict holding a state dict per part.
    """
    label = _label(obj, what)
    if isinstance(obj, (str, os.PathLike)):
        path = Path(obj)
        if not path.is_file():
            raise FileNotFoundError(f"USI3D {what} checkpoint not found: {path}")
        try:
            with warnings.catch_warnings():  # torch warns about foreign pickle protocols
                warnings.simplefilter("ignore")
                obj = torch.load(path, map_location="cpu", weights_only=True)
        except pickle.UnpicklingError as e:
            raise WeightsError(f"{path} could not be read as a USI3D {what} checkpoint: not a "
                               "torch file of tensors (it does not unpickle with weights_only="
                               "True, and liet unpickles nothing else)") from e
        except Exception as e:  # zip / storage errors of a corrupt or truncated file
            reason = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise WeightsError(f"{path} could not be read as a USI3D {what} checkpoint "
                               f"({reason[:200]})") from e
    if not isinstance(obj, Mapping):
        raise WeightsError(f"{label}: a USI3D {what} checkpoint is a dict of state dicts "
                           f"{set(parts)}, got {type(obj).__name__}")
    missing = [p for p in parts if p not in obj]
    if missing:
        raise WeightsError(f"{label}: USI3D {what} checkpoint lacks {missing[0]!r}; has "
                           f"{sorted(map(str, obj))}")
    out: dict[str, dict[str, torch.Tensor]] = {}
    for part, state in obj.items():
        if not isinstance(state, Mapping) or not all(isinstance(t, torch.Tensor)
                                                     for t in state.values()):
            raise WeightsError(f"{label}: {part!r} is not a state dict (name -> tensor)")
        out[part] = {_strip_prefixes(n): t for n, t in state.items()}
    return out


def _need(state: Mapping, key: str, where: str) -> torch.Tensor:
    try:
        return state[key]
    except KeyError:
        raise WeightsError(f"USI3D checkpoint {where!r} lacks key {key!r}") from None


def _infer_config(gen: Mapping, dis: Mapping | None) -> dict:
    g = gen["i"]
    w0 = _need(g, "enc_content.model.0.conv.weight", "i")
    n_down = sum(1 for k, t in g.items()
                 if re.fullmatch(r"enc_content\.model\.\d+\.conv\.weight", k) and t.shape[-1] == 4)
    res_idx = {int(m.group(1)) for k in g
               if (m := re.fullmatch(rf"enc_content\.model\.{n_down + 1}\.model\.(\d+)\..*", k))}
    style_convs = [k for k in g if re.fullmatch(r"enc_style\.model\.\d+\.conv\.weight", k)]
    head = max((k for k in g if re.fullmatch(r"enc_style\.model\.\d+\.weight", k)),
               key=lambda k: int(k.split(".")[2]))
    cfg = {
        "dim": int(w0.shape[0]),
        "n_downsample": n_down,
        "n_res": len(res_idx),
        "style_dim": int(g[head].shape[0]),
        "style_n_downsample": len(style_convs) - 1,
        "mlp_dim": int(_need(g, "mlp.model.0.fc.weight", "i").shape[0]),
        "n_layer": sum(1 for k in gen["fs"] if re.fullmatch(r"mlp\.model\.\d+\.fc\.weight", k)),
        "input_range": "unit",
    }
    if int(w0.shape[1]) != 3:
        raise WeightsError(f"USI3D image generator takes {int(w0.shape[1])} channels, expected 3")
    if dis is not None:
        d = dis["r"]
        cfg["dis_dim"] = int(_need(d, "cnns.0.0.conv.weight", "r").shape[0])
        cfg["dis_n_layer"] = sum(1 for k in d if re.fullmatch(r"cnns\.0\.\d+\.conv\.weight", k))
        cfg["dis_num_scales"] = len({k.split(".")[1] for k in d if k.startswith("cnns.")})
    return cfg


def _rename_generator(key: str, n_down: int, n_up: int, style_head: int) -> str | None:
    """Reference AdaINGen key -> liet Domain key (None: a dummy buffer to drop)."""
    if m := re.fullmatch(r"enc_style\.model\.(\d+)\.conv\.(\w+)", key):
        return f"style_encoder.blocks.{m[1]}.conv.{m[2]}"
    if m := re.fullmatch(rf"enc_style\.model\.{style_head}\.(\w+)", key):
        return f"style_encoder.head.{m[1]}"
    if m := re.fullmatch(r"enc_content\.model\.(\d+)\.conv\.(\w+)", key):
        return f"content_encoder.blocks.{m[1]}.conv.{m[2]}"
    if m := re.fullmatch(rf"enc_content\.model\.{n_down + 1}\.model\.(\d+)\.model\.(\d)\.conv\.(\w+)", key):
        return f"content_encoder.res.blocks.{m[1]}.block{int(m[2]) + 1}.conv.{m[3]}"
    if re.fullmatch(r"dec\.model\.0\.model\.\d+\.model\.\d\.norm\.running_(mean|var)", key):
        return None
    if m := re.fullmatch(r"dec\.model\.0\.model\.(\d+)\.model\.(\d)\.conv\.(\w+)", key):
        return f"generator.res.blocks.{m[1]}.block{int(m[2]) + 1}.conv.{m[3]}"
    if m := re.fullmatch(r"dec\.model\.(\d+)\.(conv|norm)\.(\w+)", key):
        idx = int(m[1])
        if idx == 2 * n_up + 1:
            return f"generator.out.{m[2]}.{m[3]}"
        if idx % 2 == 0 and 2 <= idx <= 2 * n_up:
            return f"generator.ups.{idx // 2 - 1}.{m[2]}.{m[3]}"
    if m := re.fullmatch(r"mlp\.model\.(\d+)\.fc\.(\w+)", key):
        return f"generator.mlp.layers.{m[1]}.{m[2]}"
    raise WeightsError(f"unrecognised key {key!r} in a USI3D generator state dict")


def _rename_mlp(key: str, where: str) -> str:
    if m := re.fullmatch(r"mlp\.model\.(\d+)\.fc\.(\w+)", key):
        return f"mlp.layers.{m[1]}.{m[2]}"
    raise WeightsError(f"unrecognised key {key!r} in USI3D {where!r}")


def _rename_discriminator(key: str, n_layer: int) -> str:
    if m := re.fullmatch(r"cnns\.(\d+)\.(\d+)\.conv\.(\w+)", key):
        return f"scales.{m[1]}.blocks.{m[2]}.conv.{m[3]}"
    if m := re.fullmatch(rf"cnns\.(\d+)\.{n_layer}\.(\w+)", key):
        return f"scales.{m[1]}.head.{m[2]}"
    raise WeightsError(f"unrecognised key {key!r} in a USI3D discriminator state dict")


def convert_usi3d_state(gen: Mapping, dis: Mapping | None, config: dict) -> dict[str, torch.Tensor]:
    """Rename reference state dicts to the keys of a liet ``usi3d`` model built with ``config``."""
    n_down = config["n_downsample"]
    style_head = config["style_n_downsample"] + 2  # convs, then the pool, then the head
    out: dict[str, torch.Tensor] = {}
    for part, domain in _GEN_PARTS.items():
        if part not in gen:
            raise WeightsError(f"USI3D generator checkpoint lacks {part!r}; has {sorted(gen)}")
        for key, t in gen[part].items():
            new = _rename_generator(key, n_down, n_down, style_head)
            if new is not None:
                out[f"domains.{domain}.{new}"] = t
    for part, prefix in (("fs", "mappings.I"), ("fm", "merger")):
        if part not in gen:
            raise WeightsError(f"USI3D generator checkpoint lacks {part!r}; has {sorted(gen)}")
        for key, t in gen[part].items():
            out[f"{prefix}.{_rename_mlp(key, part)}"] = t
    if dis is not None:
        for part, domain in _DIS_PARTS.items():
            if part not in dis:
                raise WeightsError(f"USI3D discriminator checkpoint lacks {part!r}; has {sorted(dis)}")
            for key, t in dis[part].items():
                out[f"discriminators.{domain}.{_rename_discriminator(key, config['dis_n_layer'])}"] = t
    return out


def from_usi3d(gen: Mapping | str | os.PathLike, dis: Mapping | str | os.PathLike | None = None,
               **config) -> IntrinsicModel:
    """A liet ``usi3d`` model holding a released USI3D checkpoint's weights.

    Args:
        gen: the ``gen_*.pt`` content (``{'i','r','s','fs','fm'}`` state dicts) or its path.
        dis: optionally the ``dis_*.pt`` content (``{'r','s'}``) or its path; without it the
            discriminators keep their fresh initialisation.
        **config: settings that cannot be read from the shapes (``activ``, ``pad_type``,
            ``dis_activ``, ``dis_norm``, ``dis_pad_type``); a size given here must agree with
            the checkpoint.

    Returns:
        an ``IntrinsicModel`` (``usi3d``) with ``input_range="unit"``, in the checkpoint dtype.
    """
    label = _label(gen, "generator") + ("" if dis is None else f" / {_label(dis, 'discriminator')}")
    gen_sd = _load(gen, "generator", (*_GEN_PARTS, "fs", "fm"))
    dis_sd = _load(dis, "discriminator", tuple(_DIS_PARTS)) if dis is not None else None
    try:
        inferred = _infer_config(gen_sd, dis_sd)
    except WeightsError as e:
        raise WeightsError(f"{label}: {e}") from None
    except (KeyError, ValueError, IndexError) as e:  # keys or shapes of another layout
        raise WeightsError(f"{label}: not laid out like a USI3D checkpoint ({e})") from e
    for key, value in config.items():
        if key in inferred and inferred[key] != value:
            raise WeightsError(f"config {key}={value!r} disagrees with the checkpoint ({inferred[key]!r})")
    model = MODELS.build("usi3d", **{**inferred, **config})
    try:
        state = convert_usi3d_state(gen_sd, dis_sd, model.config)
    except WeightsError as e:
        raise WeightsError(f"{label}: {e}") from None
    dtype = next(iter(state.values())).dtype
    model = model.to(dtype)
    expected = model.state_dict()
    for key, t in state.items():
        if key not in expected:
            raise WeightsError(f"converted key {key!r} has no counterpart in liet's usi3d")
        if tuple(expected[key].shape) != tuple(t.shape):
            raise WeightsError(f"shape mismatch for {key!r}: checkpoint {tuple(t.shape)}, "
                               f"model {tuple(expected[key].shape)}")
    missing = [k for k in expected if k not in state and not k.startswith("discriminators.")]
    if missing:
        raise WeightsError(f"USI3D checkpoint lacks weights for {missing[:10]}")
    model.load_state_dict(state, strict=False)
    return model
