"""Perceptual (VGG) loss ``L_VGG`` (LIET eq. 5): distance between VGG-19 feature maps.

``L_VGG = sum_l lambda_l * mean |V_l(x) - V_l(y)|`` over chosen VGG-19 layers ``l``
(default relu1_2, relu2_2, relu3_4, relu4_4 and relu5_4, equal weights 1, as in Johnson et
al. 2016 / Chen and Koltun 2017; LIET gives no weights) on ImageNet-normalised ``[0, 1]``
inputs (:func:`kornia.enhance.normalize`).

**Backbone.** The VGG-19 convolutional stack is timm's ``vgg19`` (``features``, the same
module indices as torchvision's ``vgg19().features``). It is created on the ``meta`` device
and only the layers up to the deepest requested one are materialised, so nothing deeper,
and no classifier head, is ever allocated or initialised. Its parameters are frozen
(``requires_grad=False``) and it stays in eval mode, but gradients flow to the inputs.

**Weights** come from a local file only; nothing is downloaded. Pass ``weights=path`` or set
the environment variable ``LIET_VGG19_WEIGHTS``. Accepted: ``.safetensors`` or
``.pth`` / ``.pt`` / ``.bin`` (read with ``torch.load(weights_only=True)``, so no arbitrary
object is unpickled), optionally nested under ``"state_dict"`` or ``"model"``, with keys
in torchvision / timm form ``features.0.weight``, timm ``features_only`` form
``features_0.weight`` or bare ``0.weight``; ``module.`` and ``_orig_mod.`` prefixes are
stripped and classifier keys ignored. torchvision's ``vgg19-dcbb9e9d.pth`` and timm's
``vgg19.tv_in1k`` ``model.safetensors`` both work. ``pretrained=False`` gives random
(Kaiming-normal) weights, for tests.

**Sharing.** Backbones live in a module-level cache keyed by weights file (path, size and
modification time), depth, device and dtype, and are shared by every loss instance. They
are not sub-modules of :class:`PerceptualLoss`: they never enter ``state_dict()``,
``parameters()`` or a model checkpoint. The device and dtype follow the input at each call,
so moving the loss (``.to(device)``, ``.double()``) needs nothing, and a loss inside a model
works wherever the model's tensors are. :func:`clear_backbone_cache` frees the memory.
"""

from __future__ import annotations

import copy
import math
import os
import pickle
import re
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Literal

import kornia
import torch
from torch import Tensor, nn

from liet.losses._utils import (
    Reduction,
    check_choice,
    check_reduction,
    check_same_shape,
    check_shape,
    format_shape,
)

__all__ = [
    "DEFAULT_LAYERS",
    "VGG19_LAYERS",
    "WEIGHTS_ENV_VAR",
    "PerceptualLoss",
    "clear_backbone_cache",
    "perceptual_loss",
]

WEIGHTS_ENV_VAR = "LIET_VGG19_WEIGHTS"
"""Environment variable naming the VGG-19 weights file when ``weights=`` is not given."""

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)

_VGG19_CFG: tuple[tuple[int, int], ...] = ((1, 2), (2, 2), (3, 4), (4, 4), (5, 4))  # block, convs


def _layer_names() -> tuple[str, ...]:
    names: list[str] = []
    for block, n_conv in _VGG19_CFG:
        for i in range(1, n_conv + 1):
            names += [f"conv{block}_{i}", f"relu{block}_{i}"]
        names.append(f"pool{block}")
    return tuple(names)


VGG19_LAYERS: tuple[str, ...] = _layer_names()
"""Names of the 37 modules of VGG-19's ``features``, by index (``relu1_2`` is index 3)."""

DEFAULT_LAYERS: tuple[str, ...] = ("relu1_2", "relu2_2", "relu3_4", "relu4_4", "relu5_4")

Distance = Literal["l1", "mse"]
_DISTANCES = ("l1", "mse")

_HOW_TO = (
    "PerceptualLoss needs ImageNet-trained VGG-19 weights from a local file (nothing is "
    "downloaded): pass weights='path/to/vgg19.pth' (or .safetensors) or set the "
    f"environment variable {WEIGHTS_ENV_VAR} to that path. torchvision's vgg19 ImageNet "
    "weights file vgg19-dcbb9e9d.pth (torchvision.models.VGG19_Weights.IMAGENET1K_V1, "
    "https://download.pytorch.org/models/vgg19-dcbb9e9d.pth) and timm's vgg19.tv_in1k "
    "model.safetensors both work. Use pretrained=False for random weights (tests only)."
)

_SourceKey = tuple[str, int, int] | None  # (resolved path, size, mtime_ns); None = random
_CACHE: dict[tuple[object, ...], nn.Sequential] = {}
_LOCK = threading.Lock()

_KEY_RE = re.compile(r"^(?:features[._])?(\d+)\.(weight|bias)$")
_PREFIXES = ("module.", "_orig_mod.")
_CONV_INDICES = tuple(i for i, n in enumerate(VGG19_LAYERS) if n.startswith("conv"))


def clear_backbone_cache() -> None:
    """Drop every cached VGG-19 backbone (they are rebuilt on the next use)."""
    with _LOCK:
        _CACHE.clear()


def _resolve_source(weights: str | os.PathLike[str] | None, pretrained: bool) -> _SourceKey:
    if weights is not None and not pretrained:
        raise ValueError("weights= was given with pretrained=False; drop one of them")
    if not pretrained:
        return None
    if weights is None:
        env = os.environ.get(WEIGHTS_ENV_VAR, "")
        if not env:
            raise FileNotFoundError("No VGG-19 weights given. " + _HOW_TO)
        weights = env
    path = Path(weights).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f"VGG-19 weights file not found: {str(path)!r}. " + _HOW_TO)
    stat = path.stat()
    return (str(path.resolve()), stat.st_size, stat.st_mtime_ns)


def _read_state_dict(path: Path) -> Mapping[str, Tensor]:
    suffix = path.suffix.lower()
    if suffix == ".safetensors":
        from safetensors.torch import load_file

        state: object = load_file(str(path), device="cpu")
    elif suffix in (".pth", ".pt", ".bin"):
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
        except pickle.UnpicklingError as err:
            raise ValueError(
                f"{str(path)!r} holds more than tensors and was refused (read with "
                f"weights_only=True): {err}"
            ) from err
    else:
        raise ValueError(
            f"unsupported VGG-19 weights file {str(path)!r}: expected .safetensors, .pth, "
            ".pt or .bin"
        )
    for nested in ("state_dict", "model"):
        if isinstance(state, Mapping) and isinstance(state.get(nested), Mapping):
            state = state[nested]
    if not isinstance(state, Mapping):
        raise ValueError(f"{str(path)!r} does not hold a state dict (got {type(state).__name__})")
    return {k: v for k, v in state.items() if isinstance(k, str) and isinstance(v, Tensor)}


def _map_keys(state: Mapping[str, Tensor], path: str) -> dict[str, Tensor]:
    """Map torchvision / timm VGG-19 keys to ``{index}.{weight|bias}``; ignore the rest."""
    mapped: dict[str, Tensor] = {}
    for key, value in state.items():
        stripped = key
        while stripped.startswith(_PREFIXES):
            stripped = next(stripped[len(p) :] for p in _PREFIXES if stripped.startswith(p))
        match = _KEY_RE.match(stripped)
        if match is None:
            continue
        new_key = f"{int(match.group(1))}.{match.group(2)}"
        if new_key in mapped and not torch.equal(mapped[new_key], value):
            raise ValueError(f"{path!r}: two different tensors map to VGG-19 key {new_key!r}")
        mapped[new_key] = value
    return mapped


def _build_backbone(source: _SourceKey, depth: int) -> nn.Sequential:
    """VGG-19 ``features[: depth + 1]`` on CPU in float32, frozen and in eval mode."""
    import timm  # deferred: importing timm is slow and only this loss needs it

    with torch.device("meta"):  # nothing is allocated or initialised here
        model = timm.create_model("vgg19", pretrained=False, num_classes=0)
    features = model.features[: depth + 1]
    assert isinstance(features, nn.Sequential)
    features = features.to_empty(device="cpu")
    for module in features.modules():
        if isinstance(module, nn.ReLU):
            module.inplace = False  # a tapped conv output must not be overwritten
    if source is None:
        for module in features.modules():
            if isinstance(module, nn.Conv2d):
                nn.init.kaiming_normal_(module.weight, mode="fan_out", nonlinearity="relu")
                assert module.bias is not None
                nn.init.zeros_(module.bias)
    else:
        path = source[0]
        mapped = _map_keys(_read_state_dict(Path(path)), path)
        expected = features.state_dict()
        missing = [k for k in expected if k not in mapped]
        if missing:
            found = ", ".join(sorted(state_key for state_key in mapped)[:6]) or "none"
            raise ValueError(
                f"{path!r} lacks VGG-19 weights {missing[:6]} (of {len(missing)} missing); "
                "expected keys like 'features.0.weight' (torchvision / timm) or "
                f"'features_0.weight' (timm features_only); usable keys found: {found}"
            )
        for key, ref in expected.items():
            if mapped[key].shape != ref.shape:
                raise ValueError(
                    f"{path!r}: VGG-19 weight {key!r} has shape "
                    f"{format_shape(mapped[key].shape)}, expected {format_shape(ref.shape)} "
                    "(is it a plain vgg19, not vgg19_bn?)"
                )
        features.load_state_dict({k: mapped[k] for k in expected}, strict=True)
    return features.requires_grad_(False).eval()


def _get_backbone(
    source: _SourceKey, depth: int, device: torch.device, dtype: torch.dtype
) -> nn.Sequential:
    master_key = (source, depth, "cpu", torch.float32)
    # inference_mode(False): a backbone first built under inference mode must still work
    # in training (inference tensors cannot be saved for backward).
    with _LOCK, torch.inference_mode(False):
        master = _CACHE.get(master_key)
        if master is None:
            master = _build_backbone(source, depth)
            _CACHE[master_key] = master
        key = (source, depth, str(device), dtype)
        backbone = _CACHE.get(key)
        if backbone is None:
            backbone = copy.deepcopy(master).to(device=device, dtype=dtype)
            backbone.requires_grad_(False).eval()
            _CACHE[key] = backbone
    return backbone


class _LayerSpec:
    """Validated layer names, their module indices and weights."""

    def __init__(self, layers: Sequence[str], layer_weights: Sequence[float] | None) -> None:
        if isinstance(layers, str):
            layers = (layers,)
        self.names = tuple(layers)
        if not self.names:
            raise ValueError("layers must name at least one VGG-19 layer")
        unknown = [n for n in self.names if n not in VGG19_LAYERS]
        if unknown:
            raise ValueError(f"unknown VGG-19 layers {unknown}; valid names: {VGG19_LAYERS}")
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"layers must not repeat a name, got {self.names}")
        if layer_weights is None:
            layer_weights = [1.0] * len(self.names)
        self.weights = tuple(float(w) for w in layer_weights)
        if len(self.weights) != len(self.names):
            raise ValueError(
                f"layer_weights must have one weight per layer ({len(self.names)}), "
                f"got {len(self.weights)}"
            )
        if not all(math.isfinite(w) for w in self.weights):
            raise ValueError(f"layer_weights must be finite, got {self.weights}")
        self.indices = tuple(VGG19_LAYERS.index(n) for n in self.names)
        self.depth = max(self.indices)
        # the input side must survive the max pools before the deepest layer
        self.min_size = 2 ** sum(1 for n in VGG19_LAYERS[: self.depth] if n.startswith("pool"))


def _extract(x: Tensor, spec: _LayerSpec, source: _SourceKey) -> dict[str, Tensor]:
    backbone = _get_backbone(source, spec.depth, x.device, x.dtype)
    mean = torch.tensor(IMAGENET_MEAN, device=x.device, dtype=x.dtype)
    std = torch.tensor(IMAGENET_STD, device=x.device, dtype=x.dtype)
    h = kornia.enhance.normalize(x, mean, std)
    taps = {i: n for n, i in zip(spec.names, spec.indices)}
    out: dict[str, Tensor] = {}
    for i, layer in enumerate(backbone):
        h = layer(h)
        if i in taps:
            out[taps[i]] = h
    return {n: out[n] for n in spec.names}


def _check_image(x: object, name: str, spec: _LayerSpec) -> Tensor:
    x = check_shape(x, name, ("B", 3, "H", "W"))
    if min(x.shape[-2:]) < spec.min_size:
        raise ValueError(
            f"{name} of shape {format_shape(x.shape)} is too small for VGG-19 layer "
            f"{VGG19_LAYERS[spec.depth]}: H and W must be at least {spec.min_size}"
        )
    return x


def _perceptual(
    prediction: Tensor,
    target: Tensor,
    spec: _LayerSpec,
    source: _SourceKey,
    distance: str,
    reduction: str,
) -> Tensor:
    _check_image(prediction, "prediction", spec)
    _check_image(target, "target", spec)
    check_same_shape(prediction, target, "prediction", "target")
    if target.requires_grad and torch.is_grad_enabled():
        # both sides need gradients: one batched pass
        batch = prediction.shape[0]
        feats = _extract(torch.cat([prediction, target]), spec, source)
        pairs = {n: (f[:batch], f[batch:]) for n, f in feats.items()}
    else:
        # a constant target (the usual case): its features need no graph, and the backward
        # pass runs through the prediction's half only
        f_pred = _extract(prediction, spec, source)
        with torch.no_grad():
            f_tgt = _extract(target, spec, source)
        pairs = {n: (f_pred[n], f_tgt[n]) for n in spec.names}
    total: Tensor | None = None
    for name, weight in zip(spec.names, spec.weights):
        f_pred, f_target = pairs[name]
        diff = f_pred - f_target
        d = diff.abs() if distance == "l1" else diff.square()
        if reduction == "mean":
            term = d.mean()
        elif reduction == "sum":
            term = d.sum()
        else:
            term = d.mean(dim=(1, 2, 3))
        term = weight * term
        total = term if total is None else total + term
    assert total is not None
    return total


def perceptual_loss(
    prediction: Tensor,
    target: Tensor,
    layers: Sequence[str] = DEFAULT_LAYERS,
    layer_weights: Sequence[float] | None = None,
    weights: str | os.PathLike[str] | None = None,
    pretrained: bool = True,
    distance: Distance = "l1",
    reduction: Reduction = "mean",
) -> Tensor:
    r"""Perceptual loss ``L_VGG`` (LIET eq. 5) between two images (see the module docstring).

    Prefer :class:`PerceptualLoss` in a training loop: it validates the options and finds
    the weights file once.

    Args:
        prediction: image ``(B, 3, H, W)`` in ``[0, 1]`` (e.g. the albedo ``x_RI``); ``H, W``
            at least 16 for relu5_4 (``2**`` the number of max pools before the deepest layer).
        target: image of the same shape in ``[0, 1]`` (e.g. the input ``x_I``).
        layers: VGG-19 layer names from :data:`VGG19_LAYERS`.
        layer_weights: one weight per layer; default all 1.
        weights: local weights file; default ``$LIET_VGG19_WEIGHTS``.
        pretrained: ``False`` for random weights (then ``weights`` must be ``None``).
        distance: ``"l1"`` (default) or ``"mse"`` between feature maps.
        reduction: ``"mean"`` (default; each layer's mean distance, weighted and summed) |
            ``"sum"`` (each layer's summed distance, weighted and summed) | ``"none"``
            (per-sample ``(B,)`` values whose mean is the ``"mean"`` value).

    Returns:
        A scalar, or ``(B,)`` for ``reduction="none"``.

    Raises:
        FileNotFoundError: pretrained weights requested but no file given, or a missing file;
            the message says how to supply one.
        ValueError: bad shapes, unknown layers, or a weights file that does not fit VGG-19.

    Example:
        >>> import torch
        >>> x = torch.rand(2, 3, 16, 16)
        >>> perceptual_loss(x, x, pretrained=False)
        tensor(0.)
        >>> perceptual_loss(x, x.flip(-1), layers=("relu1_2",), pretrained=False).shape
        torch.Size([])
    """
    check_choice(distance, "distance", _DISTANCES)
    check_reduction(reduction)
    spec = _LayerSpec(layers, layer_weights)
    return _perceptual(
        prediction, target, spec, _resolve_source(weights, pretrained), distance, reduction
    )


class PerceptualLoss(nn.Module):
    """Module form of :func:`perceptual_loss` (``L_VGG``, LIET eq. 5).

    Call as ``loss(prediction, target)`` with ``(B, 3, H, W)`` images in ``[0, 1]``. The
    shared, frozen VGG-19 backbone is built (or found in the cache) at construction, so a
    missing weights file fails here; it is not a sub-module and never enters
    ``state_dict()``.

    Args:
        layers: VGG-19 layer names from :data:`VGG19_LAYERS` (default :data:`DEFAULT_LAYERS`).
        layer_weights: one weight per layer; default all 1.
        weights: local weights file (``.safetensors``, ``.pth``, ``.pt``, ``.bin``); default
            ``$LIET_VGG19_WEIGHTS``.
        pretrained: ``False`` for random weights (tests); then ``weights`` must be ``None``.
        distance: ``"l1"`` (default) | ``"mse"``.
        reduction: ``"mean"`` (default) | ``"sum"`` | ``"none"``.

    Raises:
        FileNotFoundError: pretrained weights requested but none given, or a missing file.

    Example:
        >>> import torch
        >>> loss = PerceptualLoss(layers=("relu1_2", "relu2_2"), pretrained=False)
        >>> x = torch.rand(1, 3, 32, 32, requires_grad=True)
        >>> loss(x, torch.rand(1, 3, 32, 32)).backward()
        >>> x.grad is not None, len(loss.state_dict()), len(loss.backbone)
        (True, 0, 9)
    """

    def __init__(
        self,
        layers: Sequence[str] = DEFAULT_LAYERS,
        layer_weights: Sequence[float] | None = None,
        weights: str | os.PathLike[str] | None = None,
        pretrained: bool = True,
        distance: Distance = "l1",
        reduction: Reduction = "mean",
    ) -> None:
        super().__init__()
        check_choice(distance, "distance", _DISTANCES)
        check_reduction(reduction)
        self._spec = _LayerSpec(layers, layer_weights)
        self._source = _resolve_source(weights, pretrained)
        self.distance = distance
        self.reduction = reduction
        _get_backbone(self._source, self._spec.depth, torch.device("cpu"), torch.float32)

    @property
    def layers(self) -> tuple[str, ...]:
        """The compared VGG-19 layers."""
        return self._spec.names

    @property
    def layer_weights(self) -> tuple[float, ...]:
        """One weight per layer."""
        return self._spec.weights

    @property
    def weights_path(self) -> str | None:
        """The resolved weights file, or ``None`` for random weights."""
        return None if self._source is None else self._source[0]

    @property
    def backbone(self) -> nn.Sequential:
        """The shared, frozen CPU float32 backbone (VGG-19 ``features`` up to the deepest layer).

        Shared by every loss with the same weights and depth: do not modify it.
        """
        return _get_backbone(self._source, self._spec.depth, torch.device("cpu"), torch.float32)

    def features(self, x: Tensor) -> dict[str, Tensor]:
        """VGG-19 features of ``x`` ``(B, 3, H, W)`` in ``[0, 1]``, keyed by layer name."""
        return _extract(_check_image(x, "x", self._spec), self._spec, self._source)

    def forward(self, prediction: Tensor, target: Tensor) -> Tensor:
        return _perceptual(
            prediction, target, self._spec, self._source, self.distance, self.reduction
        )

    def extra_repr(self) -> str:
        return (
            f"layers={self.layers}, layer_weights={self.layer_weights}, "
            f"weights={self.weights_path!r}, distance={self.distance!r}, "
            f"reduction={self.reduction!r}"
        )
