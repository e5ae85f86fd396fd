"""Reading photos and writing decompositions for :mod:`liet.inference`.

Value conventions (the same as :mod:`liet.data.io`):

- an image is a float32 tensor (3, H, W) holding the *stored* (gamma-encoded) values in
  [0, 1]: 8-bit files / 255, 16-bit files / 65535, no linearisation;
- gray files are repeated to three channels; an alpha channel is dropped (not composited);
- JPEG and WebP files are turned upright by their EXIF orientation tag, as viewers show them;
- written images are 8 bit: ``round(clamp(x, 0, 1) * 255)``.

LiDAR intensity for IID-LI (:func:`read_lidar_for`): ``<lidar_dir>/<name>.png``, a one-channel
16-bit PNG (intensity = value / 65535) or ``<name>.npy`` (floats in [0, 1]); the valid pixels
are ``<lidar_dir>/../mask/<name>.png`` (8-bit, nonzero = valid) when that file exists,
otherwise the pixels with intensity > 0.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import Tensor

__all__ = [
    "IMAGE_EXTENSIONS",
    "ImageReadError",
    "collect_inputs",
    "read_image",
    "read_lidar_for",
    "resize_max_side",
    "write_image",
]

#: Extensions picked up when a folder is given as input (lower case).
IMAGE_EXTENSIONS: tuple[str, ...] = (".png", ".jpg", ".jpeg", ".webp")
# Formats decoded with OpenCV's colour path, which honours the EXIF orientation tag.
_EXIF_FORMATS = (".jpg", ".jpeg", ".webp")


class ImageReadError(ValueError):
    """A file that cannot be used as input; the message names the file."""


def _imread(path: Path) -> np.ndarray:
    if not path.exists():
        raise ImageReadError(f"{path}: no such file")
    if not path.is_file():
        raise ImageReadError(f"{path}: not a file")
    flags = cv2.IMREAD_COLOR if path.suffix.lower() in _EXIF_FORMATS else cv2.IMREAD_UNCHANGED
    try:
        # np.fromfile + imdecode copes with non-ASCII paths on every platform.
        data = np.fromfile(str(path), dtype=np.uint8)
        arr = cv2.imdecode(data, flags) if data.size else None
    except (OSError, cv2.error) as e:
        raise ImageReadError(f"{path}: cannot read ({e})") from e
    if arr is None or arr.size == 0:
        raise ImageReadError(f"{path}: not a readable image (corrupt, empty or unsupported format)")
    return arr


def read_image(path: str | os.PathLike) -> Tensor:
    """Read a photo as a float32 tensor (3, H, W) of stored values in [0, 1].

    8-bit files are divided by 255 and 16-bit files by 65535; gray images are repeated to
    three channels; an alpha channel is dropped; JPEG / WebP follow their EXIF orientation.

    Raises:
        ImageReadError: missing, unreadable or corrupt file, or an unsupported sample type
            or channel count; the message names the file.

    Example:
        >>> import tempfile, os, torch
        >>> from liet.inference import read_image, write_image
        >>> p = os.path.join(tempfile.mkdtemp(), "x.png")
        >>> write_image(p, torch.full((3, 5, 7), 0.5))
        >>> x = read_image(p)
        >>> x.shape, x.dtype, round(float(x.mean()), 3)
        (torch.Size([3, 5, 7]), torch.float32, 0.502)
    """
    path = Path(path)
    arr = _imread(path)
    if arr.dtype == np.uint8:
        scale = 255.0
    elif arr.dtype == np.uint16:
        scale = 65535.0
    else:
        raise ImageReadError(f"{path}: unsupported sample type {arr.dtype} (need 8 or 16 bit)")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim == 2:
        arr = np.repeat(arr[:, :, None], 3, axis=2)
    elif arr.ndim == 3 and arr.shape[2] == 2:  # gray + alpha
        arr = np.repeat(arr[:, :, :1], 3, axis=2)
    elif arr.ndim == 3 and arr.shape[2] in (3, 4):  # BGR(A) -> RGB
        arr = arr[:, :, 2::-1]
    else:
        raise ImageReadError(f"{path}: unsupported image shape {arr.shape} (need gray or RGB(A))")
    x = np.ascontiguousarray(arr.transpose(2, 0, 1), dtype=np.float32) / np.float32(scale)
    return torch.from_numpy(x)


def _to_hwc_uint8(image: Tensor | np.ndarray) -> np.ndarray:
    x = image.detach().to("cpu", torch.float32).numpy() if isinstance(image, Tensor) else image
    x = np.asarray(x)
    if x.ndim == 2:
        x = x[None]
    if x.ndim != 3 or x.shape[0] not in (1, 3):
        raise ValueError(f"write_image needs (3, H, W), (1, H, W) or (H, W), got {x.shape}")
    if x.dtype != np.uint8:
        x = np.nan_to_num(x.astype(np.float32), nan=0.0)
        x = np.rint(np.clip(x, 0.0, 1.0) * 255.0).astype(np.uint8)
    return np.ascontiguousarray(x.transpose(1, 2, 0))


def write_image(path: str | os.PathLike, image: Tensor | np.ndarray) -> None:
    """Write an image in [0, 1] as an 8-bit file (format from the extension; PNG advised).

    Args:
        path: destination; parent folders are created.
        image: (3, H, W) RGB, or (1, H, W) / (H, W) gray, floats in [0, 1] (stored as
            ``round(clamp(x, 0, 1) * 255)``, NaN as 0) or uint8.

    Raises:
        ValueError: wrong shape.
        OSError: the file cannot be written.
    """
    path = Path(path)
    hwc = _to_hwc_uint8(image)
    if hwc.shape[2] == 3:
        hwc = np.ascontiguousarray(hwc[:, :, ::-1])  # RGB -> BGR for OpenCV
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(path.suffix or ".png", hwc)
    if not ok:
        raise OSError(f"cannot encode an image as {path.suffix or '.png'} for {path}")
    buf.tofile(str(path))


def resize_max_side(image: Tensor, max_side: int | None) -> Tensor:
    """Shrink (3, H, W) so that its longer side is at most ``max_side`` (aspect kept).

    Uses area interpolation (``cv2.INTER_AREA``); the new size is
    ``round(H * s), round(W * s)`` with ``s = max_side / max(H, W)`` (each at least 1).
    Images already small enough, and ``max_side=None``, are returned unchanged.
    """
    if max_side is None:
        return image
    if max_side < 1:
        raise ValueError(f"max_side must be >= 1, got {max_side}")
    h, w = image.shape[-2:]
    if max(h, w) <= max_side:
        return image
    s = max_side / max(h, w)
    size = (max(1, round(w * s)), max(1, round(h * s)))  # OpenCV wants (W, H)
    hwc = image.permute(1, 2, 0).contiguous().numpy()
    out = cv2.resize(hwc, size, interpolation=cv2.INTER_AREA)
    if out.ndim == 2:
        out = out[:, :, None]
    return torch.from_numpy(np.ascontiguousarray(out.transpose(2, 0, 1)))


def read_lidar_for(
    name: str, lidar_dir: str | os.PathLike, size: tuple[int, int], out_size: tuple[int, int]
) -> tuple[Tensor, Tensor]:
    """LiDAR intensity and validity mask of image ``name`` for IID-LI.

    Args:
        name: the image's file stem.
        lidar_dir: folder with ``<name>.png`` (16-bit, value / 65535) or ``<name>.npy``;
            ``<lidar_dir>/../mask/<name>.png`` is the mask when it exists.
        size: (H, W) of the image as read; the LiDAR map must have this size.
        out_size: (H, W) to resize to (after ``--max-side``); nearest-neighbour, so that
            sparse returns stay returns and empty pixels stay empty.

    Returns:
        ``(lidar, mask)``, each float32 (1, H', W'): intensity in [0, 1], mask in {0, 1}.

    Raises:
        ImageReadError: no LiDAR file, an unreadable one, or a size mismatch (naming it).
    """
    from liet.data.errors import DatasetError
    from liet.data.io import read_lidar, read_mask

    lidar_dir = Path(lidar_dir)
    candidates = [lidar_dir / f"{name}.png", lidar_dir / f"{name}.npy"]
    path = next((p for p in candidates if p.is_file()), None)
    if path is None:
        raise ImageReadError(
            f"no LiDAR intensity for {name!r}: expected {candidates[0]} (16-bit PNG) "
            f"or {candidates[1]}"
        )
    mask_path = lidar_dir.parent / "mask" / f"{name}.png"
    try:
        lidar = read_lidar(path)
        mask = read_mask(mask_path) if mask_path.is_file() else lidar > 0
    except DatasetError as e:
        raise ImageReadError(str(e)) from e
    for what, p, arr in (("LiDAR map", path, lidar), ("mask", mask_path, mask)):
        if arr.shape != tuple(size):
            raise ImageReadError(
                f"{p}: {what} is {arr.shape[0]}x{arr.shape[1]} but the image is "
                f"{size[0]}x{size[1]}"
            )
    lidar = lidar * mask
    if tuple(out_size) != tuple(size):
        dsize = (out_size[1], out_size[0])
        lidar = cv2.resize(lidar, dsize, interpolation=cv2.INTER_NEAREST)
        mask = cv2.resize(mask.astype(np.uint8), dsize, interpolation=cv2.INTER_NEAREST) > 0
    return (
        torch.from_numpy(np.ascontiguousarray(lidar, dtype=np.float32))[None],
        torch.from_numpy(mask.astype(np.float32))[None],
    )


def _looks_like_output(path: Path) -> bool:
    return path.stem.endswith(("_albedo", "_shade", "_side"))


def collect_inputs(
    inputs: Iterable[str | os.PathLike], skip_outputs_in: str | os.PathLike | None = None
) -> list[Path]:
    """Expand files and folders into the list of files to decompose.

    A folder contributes its files with an extension in :data:`IMAGE_EXTENSIONS`
    (case-insensitive, non-recursive, hidden files skipped, sorted by name). A file is kept
    whatever its extension (reading it reports a problem); a missing path is kept too, so
    that it is reported as a failure. Duplicates are dropped.

    Args:
        inputs: files and folders.
        skip_outputs_in: when a listed folder is this one (the output folder), its
            ``*_albedo`` / ``*_shade`` / ``*_side`` files are skipped, so a rerun does not
            decompose earlier results.
    """
    skip = Path(skip_outputs_in).resolve() if skip_outputs_in is not None else None
    out: list[Path] = []
    seen: set[Path] = set()
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            is_out = skip is not None and p.resolve() == skip
            files = sorted(
                (c for c in p.iterdir()
                 if c.is_file() and not c.name.startswith(".")
                 and c.suffix.lower() in IMAGE_EXTENSIONS
                 and not (is_out and _looks_like_output(c))),
                key=lambda c: c.name,
            )
        else:
            files = [p]
        for f in files:
            key = f.resolve()
            if key not in seen:
                seen.add(key)
                out.append(f)
    return out
