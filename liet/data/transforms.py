"""Joint training augmentation of an image, its LiDAR map, mask and ground truth.

Built on :mod:`kornia.augmentation`: one ``AugmentationSequential`` transforms every
spatial entry of an item with the same random parameters. Continuous images (``image``,
``albedo``, ``shade``) go through the ``"input"`` data key (bilinear, antialiased when
shrinking); sparse maps (``lidar``, ``mask``, ``shadow``) go through the ``"mask"`` data
key, i.e. nearest-neighbour resampling, so every LiDAR value in the output is a value of
the input and never a blend of a return with an empty pixel. Photometric jitter touches
``image`` only. Random numbers come from torch's global generator, so with a fixed
``torch.manual_seed`` (and the DataLoader's per-worker seeding) runs are reproducible.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import kornia.augmentation as K
from kornia.constants import DataKey, Resample
from torch import Tensor

__all__ = ["CONTINUOUS_KEYS", "SPARSE_KEYS", "TrainTransform"]

#: Item entries resampled bilinearly (3, H, W) images in [0, 1].
CONTINUOUS_KEYS: tuple[str, ...] = ("image", "albedo", "shade")
#: Item entries resampled with nearest neighbour: (1, H, W) maps.
SPARSE_KEYS: tuple[str, ...] = ("lidar", "mask", "shadow")

_MASK_ARGS = {
    DataKey.MASK: {"resample": Resample.NEAREST, "align_corners": None, "antialias": False}
}


def _pair(size: int | tuple[int, int]) -> tuple[int, int]:
    if isinstance(size, int):
        return (size, size)
    h, w = size
    return (int(h), int(w))


class TrainTransform:
    """Shorter-side resize, random crop, horizontal flip and optional colour jitter.

    Applied to one dataset item (a dict of (C, H, W) tensors, e.g. from
    :class:`~liet.data.PairedDataset` or :class:`~liet.data.DomainDataset`); entries that
    are not tensors (``name``) pass through. Every spatial entry gets the same geometry.

    Args:
        crop: output size, an int (square) or (height, width); ``None`` keeps the size.
        resize: if given, first resize so that the shorter side has this many pixels
            (aspect ratio kept). It must be at least the crop's larger side. If the
            (resized) input is still smaller than ``crop``, it is scaled up just enough
            to cover the crop instead of padded.
        flip: random horizontal flip with probability 0.5.
        jitter: strength of ``kornia.augmentation.ColorJitter`` on ``image`` only
            (brightness, contrast and saturation ``jitter``, hue ``jitter / 4``);
            0 (default) switches it off.

    Example:
        >>> import torch
        >>> t = TrainTransform(crop=32, resize=48)
        >>> item = {"image": torch.rand(3, 60, 80), "lidar": torch.zeros(1, 60, 80),
        ...         "mask": torch.zeros(1, 60, 80), "name": "a"}
        >>> out = t(item)
        >>> tuple(out["image"].shape), tuple(out["lidar"].shape), out["name"]
        ((3, 32, 32), (1, 32, 32), 'a')
    """

    def __init__(
        self,
        crop: int | tuple[int, int] | None = 256,
        resize: int | None = None,
        flip: bool = True,
        jitter: float = 0.0,
    ) -> None:
        self.crop = None if crop is None else _pair(crop)
        if self.crop is not None and min(self.crop) < 1:
            raise ValueError(f"crop must be positive, got {crop}")
        if resize is not None:
            resize = int(resize)
            if resize < 1 or (self.crop is not None and resize < max(self.crop)):
                raise ValueError(f"resize ({resize}) must be >= the crop's larger side {self.crop}")
        if jitter < 0:
            raise ValueError(f"jitter must be >= 0, got {jitter}")
        self.resize = resize
        self.flip = bool(flip)
        self.jitter = float(jitter)
        self._pipelines: dict[int | None, K.AugmentationSequential] = {}
        self._color = (
            K.ColorJitter(self.jitter, self.jitter, self.jitter, min(self.jitter / 4, 0.5), p=1.0)
            if self.jitter > 0
            else None
        )

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(crop={self.crop}, resize={self.resize}, flip={self.flip}, "
            f"jitter={self.jitter})"
        )

    def _short_side(self, h: int, w: int) -> int | None:
        """The shorter-side length to resize to, or None for no resize."""
        short = self.resize
        if self.crop is None:
            return short
        ch, cw = self.crop
        if short is not None:
            scale = short / min(h, w)
            h, w = int(h * scale), int(w * scale)
        if h >= ch and w >= cw:
            return short
        # scale up just enough to cover the crop (+1 guards the truncation of the long side)
        need = max(ch / h, cw / w)
        return int(min(h, w) * need) + 1

    def _pipeline(self, short: int | None) -> K.AugmentationSequential:
        if short not in self._pipelines:
            ops: list[Any] = []
            if short is not None:
                ops.append(K.Resize(short, side="short", antialias=True))
            if self.crop is not None:
                ops.append(K.RandomCrop(self.crop))
            if self.flip:
                ops.append(K.RandomHorizontalFlip(p=0.5))
            if not ops:
                ops.append(K.RandomHorizontalFlip(p=0.0))
            self._pipelines[short] = K.AugmentationSequential(
                *ops, data_keys=None, extra_args=_MASK_ARGS
            )
        return self._pipelines[short]

    def __call__(self, item: Mapping[str, Any]) -> dict[str, Any]:
        """Transform one item; returns a new dict with the same keys.

        Args:
            item: ``image`` (3, H, W) in [0, 1] is required; ``albedo``, ``shade`` (3, H, W),
                ``lidar``, ``mask``, ``shadow`` (1, H, W) are optional and must share H, W.
        """
        if "image" not in item:
            raise KeyError("TrainTransform needs an 'image' entry")
        image = item["image"]
        h, w = int(image.shape[-2]), int(image.shape[-1])
        keys = [k for k in (*CONTINUOUS_KEYS, *SPARSE_KEYS) if isinstance(item.get(k), Tensor)]
        for k in keys:
            if tuple(item[k].shape[-2:]) != (h, w):
                raise ValueError(f"{k} has size {tuple(item[k].shape[-2:])}, image has {(h, w)}")
        tensors = [item[k].unsqueeze(0) for k in keys]
        data_keys = ["input" if k in CONTINUOUS_KEYS else "mask" for k in keys]
        out_list = self._pipeline(self._short_side(h, w))(*tensors, data_keys=data_keys)
        if isinstance(out_list, Tensor):
            out_list = [out_list]
        out = dict(item)
        for k, t in zip(keys, out_list):
            t = t.squeeze(0)
            out[k] = t.clamp(0.0, 1.0) if k in CONTINUOUS_KEYS else t
        if self._color is not None:
            out["image"] = self._color(out["image"].unsqueeze(0)).squeeze(0).clamp(0.0, 1.0)
        return out
