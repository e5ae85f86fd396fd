"""The paired image + LiDAR dataset over the project's layout (docs/data.md).

::

    <root>/image/<name>.png      RGB (8 or 16 bit; gray and RGBA are converted)
    <root>/lidar/<name>.png      16-bit one-channel intensity (value / 65535), or <name>.npy
    <root>/mask/<name>.png       optional 8-bit validity mask (255 = LiDAR return)
    <root>/albedo|shade/<name>.png, shadow/<name>.png   optional ground truth
    <root>/splits/<split>.txt    optional name lists
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset
from tqdm.auto import tqdm

from liet.data.errors import DatasetError
from liet.data.io import (
    IMAGE_EXTENSIONS,
    LIDAR_EXTENSIONS,
    list_files,
    read_image,
    read_lidar,
    read_mask,
)

__all__ = ["GROUND_TRUTH_KEYS", "PairedDataset", "read_split"]

#: Optional ground-truth folders and the item keys they fill.
GROUND_TRUTH_KEYS: tuple[str, ...] = ("albedo", "shade", "shadow")

Transform = Callable[[dict[str, Any]], dict[str, Any]]


def read_split(path: str | os.PathLike) -> list[str]:
    """Read a split file: one name per line; blank lines and ``#`` comments are skipped.

    A name may carry an image extension (``a.png``), which is dropped.

    Raises:
        DatasetError: the file is missing or lists no name.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"split file not found: {path}")
    names: list[str] = []
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        stem, ext = os.path.splitext(line)
        names.append(stem if ext.lower() in IMAGE_EXTENSIONS else line)
    if not names:
        raise DatasetError(f"empty split: {path} lists no names")
    return names


def _chw(arr: np.ndarray) -> torch.Tensor:
    """(H, W, C) or (H, W) numpy -> (C, H, W) float32 tensor."""
    if arr.ndim == 2:
        arr = arr[:, :, None]
    return torch.from_numpy(np.ascontiguousarray(arr.transpose(2, 0, 1), dtype=np.float32))


class PairedDataset(Dataset):
    """Images paired with projected LiDAR intensity maps.

    Items are dicts:

    - ``image``: (3, H, W) float32 in [0, 1], the stored (gamma-encoded) file values / 255
      (or / 65535 for 16-bit files); **no linearisation**.
    - ``lidar``: (1, H, W) float32 in [0, 1], zero where ``mask`` is 0.
    - ``mask``: (1, H, W) float32 in {0, 1}: the mask file, else ``lidar > 0``.
    - ``name``: str, the file stem.
    - when the folders exist (and ``ground_truth``): ``albedo``, ``shade`` (3, H, W) in
      [0, 1] (stored values, as ``image``) and ``shadow`` (1, H, W) in {0, 1}.

    Args:
        root: dataset folder holding ``image/`` and ``lidar/``.
        split: ``"train"``, ``"test"`` (or any ``splits/<split>.txt``), or ``None`` for
            every name. Without ``splits/train.txt`` every name is train.
        transform: callable applied to each item dict, e.g. :class:`~liet.data.TrainTransform`.
        ground_truth: load ``albedo`` / ``shade`` / ``shadow`` when present.

    Raises:
        DatasetError: a missing folder, an image without LiDAR map or the reverse, a
            missing or empty split or one naming a missing image, a missing mask or
            ground-truth file where the folder exists. Problems inside files (size
            mismatch, corrupt file, bit depth, NaN) are raised by ``__getitem__``;
            :meth:`check` reads every item to find them up front.
    """

    def __init__(
        self,
        root: str | os.PathLike,
        split: str | None = "train",
        transform: Transform | None = None,
        *,
        ground_truth: bool = True,
    ) -> None:
        self.root = Path(root)
        self.split = split
        self.transform = transform
        if not self.root.is_dir():
            raise DatasetError(f"dataset folder not found: {self.root}")
        for sub in ("image", "lidar"):
            if not (self.root / sub).is_dir():
                raise DatasetError(f"dataset {self.root} has no {sub}/ folder")
        images = list_files(self.root / "image", IMAGE_EXTENSIONS)
        lidars = list_files(self.root / "lidar", LIDAR_EXTENSIONS)
        for name, path in images.items():
            if name not in lidars:
                raise DatasetError(
                    f"image without a LiDAR map: {path} (no lidar/{name}.png or .npy)"
                )
        for name, path in lidars.items():
            if name not in images:
                raise DatasetError(f"LiDAR map without an image: {path} (no image/{name}.*)")
        if not images:
            raise DatasetError(f"dataset {self.root} holds no images in {self.root / 'image'}")

        if split is None:
            names = sorted(images)
        else:
            split_file = self.root / "splits" / f"{split}.txt"
            if not split_file.is_file() and split == "train":
                names = sorted(images)
            else:
                names = read_split(split_file)
                for name in names:
                    if name not in images:
                        raise DatasetError(
                            f"{split_file} names {name!r}, but there is no image/{name}.*"
                        )
        self.names: list[str] = names
        self._images = {n: images[n] for n in names}
        self._lidars = {n: lidars[n] for n in names}
        self._masks = self._optional_folder("mask", (".png",))
        self._gt: dict[str, dict[str, Path]] = {}
        if ground_truth:
            for key in GROUND_TRUTH_KEYS:
                files = self._optional_folder(
                    key, (".png",) if key == "shadow" else IMAGE_EXTENSIONS
                )
                if files is not None:
                    self._gt[key] = files

    def _optional_folder(self, sub: str, extensions: tuple[str, ...]) -> dict[str, Path] | None:
        folder = self.root / sub
        if not folder.is_dir():
            return None
        files = list_files(folder, extensions)
        for name in self.names:
            if name not in files:
                raise DatasetError(
                    f"{folder} exists but has no file for {name!r} ({self._images[name]})"
                )
        return {n: files[n] for n in self.names}

    @property
    def ground_truth_keys(self) -> tuple[str, ...]:
        """The ground-truth entries every item of this dataset holds."""
        return tuple(self._gt)

    def __len__(self) -> int:
        return len(self.names)

    def load(self, index: int) -> dict[str, Any]:
        """Read item ``index`` without the transform (see the class docstring for the keys)."""
        name = self.names[index]
        image_path = self._images[name]
        image = read_image(image_path)
        h, w = image.shape[:2]

        def same_size(arr: np.ndarray, path: Path) -> np.ndarray:
            if arr.shape[:2] != (h, w):
                raise DatasetError(
                    f"size mismatch: {path} is {arr.shape[0]}x{arr.shape[1]}, "
                    f"but its image {image_path} is {h}x{w}"
                )
            return arr

        lidar_path = self._lidars[name]
        lidar = same_size(read_lidar(lidar_path), lidar_path)
        if self._masks is not None:
            mask_path = self._masks[name]
            mask = same_size(read_mask(mask_path), mask_path)
        else:
            mask = lidar > 0
        lidar = np.where(mask, lidar, np.float32(0.0))
        item: dict[str, Any] = {
            "image": _chw(image),
            "lidar": _chw(lidar),
            "mask": _chw(mask.astype(np.float32)),
            "name": name,
        }
        for key, files in self._gt.items():
            path = files[name]
            arr = read_mask(path).astype(np.float32) if key == "shadow" else read_image(path)
            item[key] = _chw(same_size(arr, path))
        return item

    def __getitem__(self, index: int) -> dict[str, Any]:
        item = self.load(index)
        if self.transform is not None:
            item = self.transform(item)
        return item

    def check(self, max_errors: int = 20, progress: bool | None = False) -> dict[str, Any]:
        """Read every item once; raise one :class:`DatasetError` listing the problems found.

        Args:
            max_errors: stop after this many problems.
            progress: a tqdm bar on stderr (``None``: only when stderr is a terminal).

        Returns:
            Counts of what was read: ``items``, ``lidar_fraction`` (mean share of pixels
            with a LiDAR return), ``ground_truth`` (the ground-truth entries of every item).
        """
        errors: list[str] = []
        covered = 0.0
        for i in tqdm(range(len(self)), desc=f"check {self.root.name}", unit="item",
                      dynamic_ncols=True, disable=(None if progress is None else not progress)):
            try:
                item = self.load(i)
            except DatasetError as e:
                errors.append(str(e))
                if len(errors) >= max_errors:
                    break
                continue
            covered += float(item["mask"].mean())
        if errors:
            raise DatasetError(
                f"{len(errors)} problem(s) in {self.root}:\n  " + "\n  ".join(errors)
            )
        return {
            "items": len(self),
            "lidar_fraction": covered / len(self) if len(self) else 0.0,
            "ground_truth": list(self.ground_truth_keys),
        }

    def __repr__(self) -> str:
        gt = f", ground truth {list(self._gt)}" if self._gt else ""
        name = type(self).__name__
        return f"{name}({str(self.root)!r}, split={self.split!r}, {len(self)} items{gt})"
