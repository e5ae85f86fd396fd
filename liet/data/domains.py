"""Unpaired albedo and shade samples: the R and S domains the models learn from.

Two layouts are read:

- a plain folder per domain, ``<domain_root>/albedo/*`` and ``<domain_root>/shade/*``
  (png, jpg, webp, ...; any size) -- the synthetic dataset writes
  ``<dataset>/domains/albedo`` and ``<dataset>/domains/shade``;
- FSVG's own layout, ``<fsvg>/gta_<split>/<id>_final.webp`` and ``<id>_albedo.webp``
  with list files ``<fsvg>/gt_sets/gta_<split>.txt``. FSVG holds no shade frames: a
  shade sample is ``final / max(albedo, floor)`` per channel, clipped to [0, 1].

Items are ``{"image": (3, H, W) float32 in [0, 1], "name": str}`` with the stored
(gamma-encoded) file values, not linearised. Sizes differ between samples, so give the
dataset a transform (e.g. :class:`~liet.data.TrainTransform`) before batching.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from torch.utils.data import Dataset

from liet.data.errors import DatasetError
from liet.data.io import IMAGE_EXTENSIONS, list_files, read_image
from liet.data.paired import _chw

__all__ = ["DOMAINS", "DomainDataset", "FSVGDataset", "domain_dataset", "is_fsvg_root"]

#: The two unpaired domains.
DOMAINS: tuple[str, ...] = ("albedo", "shade")

Transform = Callable[[dict[str, Any]], dict[str, Any]]


def _check_domain(domain: str) -> None:
    if domain not in DOMAINS:
        raise ValueError(f"domain must be one of {DOMAINS}, got {domain!r}")


class DomainDataset(Dataset):
    """All images of one folder, as samples of one domain.

    Args:
        folder: e.g. ``<domain_root>/albedo``; files with the extensions of
            :data:`~liet.data.io.IMAGE_EXTENSIONS` are used, sorted by name.
        transform: callable applied to each ``{"image", "name"}`` item.

    Raises:
        DatasetError: the folder is missing or holds no image.
    """

    def __init__(self, folder: str | os.PathLike, transform: Transform | None = None) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise DatasetError(f"domain folder not found: {self.folder}")
        files = list_files(self.folder, IMAGE_EXTENSIONS)
        if not files:
            raise DatasetError(f"domain folder {self.folder} holds no images {IMAGE_EXTENSIONS}")
        self.names: list[str] = sorted(files)
        self._files = files
        self.transform = transform

    def __len__(self) -> int:
        return len(self.names)

    def __getitem__(self, index: int) -> dict[str, Any]:
        name = self.names[index]
        item: dict[str, Any] = {"image": _chw(read_image(self._files[name])), "name": name}
        if self.transform is not None:
            item = self.transform(item)
        return item

    def __repr__(self) -> str:
        return f"{type(self).__name__}({str(self.folder)!r}, {len(self)} images)"


_FSVG_FILE = re.compile(r"^(?P<id>.+)_(?P<kind>final|albedo)$")


def _fsvg_id(token: str) -> str:
    """An FSVG list entry -> its id.

    Entries may be ``00001``, ``00001_final.webp`` or ``gta_train/00001_albedo.webp``.
    """
    stem = os.path.basename(token)
    base, ext = os.path.splitext(stem)
    if ext.lower() in IMAGE_EXTENSIONS:
        stem = base
    m = _FSVG_FILE.match(stem)
    return m.group("id") if m else stem


def is_fsvg_root(root: str | os.PathLike) -> bool:
    """Whether ``root`` looks like FSVG's layout (a ``gt_sets/`` or ``gta_*/`` folder)."""
    root = Path(root)
    return (root / "gt_sets").is_dir() or any(p.is_dir() for p in root.glob("gta_*"))


class FSVGDataset(Dataset):
    """Albedo or shade samples from FSVG's layout.

    Args:
        root: the FSVG folder holding ``gta_<split>/`` and (optionally) ``gt_sets/``.
        domain: ``"albedo"`` (the ``_albedo`` frames) or ``"shade"``
            (``final / max(albedo, albedo_floor)`` per channel, clipped to [0, 1]).
        split: the ``<split>`` of ``gta_<split>``.
        transform: callable applied to each item.
        albedo_floor: lower bound on the albedo (in [0, 1] file units) in the division.

    The ids come from ``gt_sets/gta_<split>.txt`` (first token of each line; an entry may
    be a bare id or a file name / path of either frame); without that file, every
    ``*_final.*`` frame of ``gta_<split>/`` is used.

    Raises:
        DatasetError: missing folder, empty or missing list, a listed id without its
            albedo (or, for shade, final) frame.
    """

    def __init__(
        self,
        root: str | os.PathLike,
        domain: str = "albedo",
        split: str = "train",
        transform: Transform | None = None,
        albedo_floor: float = 0.01,
    ) -> None:
        _check_domain(domain)
        if not 0 < albedo_floor < 1:
            raise ValueError(f"albedo_floor must be in (0, 1), got {albedo_floor}")
        self.root = Path(root)
        self.domain = domain
        self.split = split
        self.transform = transform
        self.albedo_floor = float(albedo_floor)
        folder = self.root / f"gta_{split}"
        if not folder.is_dir():
            raise DatasetError(f"FSVG folder not found: {folder}")
        frames: dict[tuple[str, str], Path] = {}
        for path in sorted(folder.iterdir()):
            if path.suffix.lower() not in IMAGE_EXTENSIONS:
                continue
            m = _FSVG_FILE.match(path.stem)
            if m:
                frames.setdefault((m.group("id"), m.group("kind")), path)
        list_file = self.root / "gt_sets" / f"gta_{split}.txt"
        if list_file.is_file():
            ids = [
                _fsvg_id(line.split()[0])
                for line in list_file.read_text().splitlines()
                if line.strip()
            ]
            if not ids:
                raise DatasetError(f"empty split: {list_file} lists no frames")
            source = str(list_file)
        else:
            ids = sorted({i for (i, kind) in frames if kind == "final"})
            if not ids:
                raise DatasetError(
                    f"{folder} holds no <id>_final.* frames (and there is no {list_file})"
                )
            source = str(folder)
        needed = ("albedo",) if domain == "albedo" else ("final", "albedo")
        self._files: list[dict[str, Path]] = []
        for i in ids:
            entry: dict[str, Path] = {}
            for kind in needed:
                if (i, kind) not in frames:
                    raise DatasetError(
                        f"{source} lists {i!r}, but {folder}/{i}_{kind}.webp is missing"
                    )
                entry[kind] = frames[(i, kind)]
            self._files.append(entry)
        self.names: list[str] = list(ids)

    def __len__(self) -> int:
        return len(self.names)

    def __getitem__(self, index: int) -> dict[str, Any]:
        files = self._files[index]
        albedo = read_image(files["albedo"])
        if self.domain == "albedo":
            sample = albedo
        else:
            final = read_image(files["final"])
            if final.shape != albedo.shape:
                raise DatasetError(
                    f"size mismatch: {files['final']} is {final.shape[:2]}, "
                    f"{files['albedo']} is {albedo.shape[:2]}"
                )
            sample = np.clip(final / np.maximum(albedo, np.float32(self.albedo_floor)), 0.0, 1.0)
        item: dict[str, Any] = {"image": _chw(sample), "name": self.names[index]}
        if self.transform is not None:
            item = self.transform(item)
        return item

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}({str(self.root)!r}, domain={self.domain!r}, "
            f"split={self.split!r}, {len(self)} frames)"
        )


def domain_dataset(
    root: str | os.PathLike,
    domain: str,
    transform: Transform | None = None,
    *,
    split: str = "train",
    albedo_floor: float = 0.01,
) -> DomainDataset | FSVGDataset:
    """Open the ``domain`` ("albedo" or "shade") samples under ``root``, whichever layout.

    ``root`` may be an FSVG folder (see :func:`is_fsvg_root`), a dataset whose ``domains/``
    folder holds ``albedo/`` and ``shade/`` (the synthetic dataset's layout; checked first,
    since a paired dataset's own ``albedo/`` and ``shade/`` are its ground truth), or a
    domain root holding ``albedo/`` and ``shade/`` directly.

    Raises:
        DatasetError: no layout matches.
    """
    _check_domain(domain)
    root = Path(root)
    if is_fsvg_root(root):
        return FSVGDataset(root, domain, split, transform, albedo_floor)
    for candidate in (root / "domains" / domain, root / domain):
        if candidate.is_dir():
            return DomainDataset(candidate, transform)
    raise DatasetError(
        f"no {domain} samples under {root}: expected {root / 'domains' / domain}/, "
        f"{root / domain}/ or FSVG's gta_<split>/ layout"
    )
