"""Reading photos and writing decompositions for :mod:`liet.inference`.

Photos are read with the one image reader of liet, :func:`liet.data.io.read_image`
(same layouts, conversions and errors as the datasets); this module turns them into the
(3, H, W) tensors the models take. Value conventions:

- an image is a float32 tensor (3, H, W) holding the *stored* (gamma-encoded) values in
  [0, 1]: 8-bit files / 255, 16-bit files / 65535, no linearisation;
- gray files are repeated to three channels; an alpha channel is dropped (not composited);
- an EXIF orientation tag is applied (photos come out upright, as viewers show them);
- written images are 8 bit: ``round(clamp(x, 0, 1) * 255)``.

LiDAR intensity for IID-LI (:func:`read_lidar_for`): ``<lidar_dir>/<name>.png``, a one-channel
16-bit PNG (intensity = value / 65535) or ``<name>.npy`` (floats in [0, 1]); the valid pixels
are ``<lidar_dir>/../mask/<name>.png`` (8-bit, nonzero = valid) when that file exists,
otherwise the pixels with intensity > 0.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import Tensor

from liet.data.errors import DatasetError
from liet.data.io import IMAGE_EXTENSIONS, read_image, read_lidar, read_mask

__all__ = [
    "IMAGE_EXTENSIONS",
    "ImageReadError",
    "collect_inputs",
    "encode_image",
    "read_image_tensor",
    "read_lidar_for",
    "resize_max_side",
    "write_image",
]

#: The error of every unusable input file: :class:`liet.data.DatasetError` (a ``ValueError``
#: naming the file), under the name earlier versions of :mod:`liet.inference` used.
ImageReadError = DatasetError


def read_image_tensor(path: str | os.PathLike) -> Tensor:
    """:func:`liet.data.io.read_image` as a float32 tensor (3, H, W) of stored values in [0, 1].

    Raises:
        DatasetError: missing, unreadable or corrupt file (named).

    Example:
        >>> import tempfile, os, torch
        >>> from liet.inference import read_image_tensor, write_image
        >>> p = os.path.join(tempfile.mkdtemp(), "x.png")
        >>> write_image(p, torch.full((3, 5, 7), 0.5))
        >>> x = read_image_tensor(p)
        >>> x.shape, x.dtype, round(float(x.mean()), 3)
        (torch.Size([3, 5, 7]), torch.float32, 0.502)
    """
    return torch.from_numpy(read_image(path)).permute(2, 0, 1).contiguous()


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


def encode_image(image: Tensor | np.ndarray, ext: str = ".png") -> bytes:
    """Encode an image in [0, 1] as an 8-bit file's bytes (format from ``ext``).

    Args:
        image: (3, H, W) RGB, or (1, H, W) / (H, W) gray, floats in [0, 1] (stored as
            ``round(clamp(x, 0, 1) * 255)``, NaN as 0) or uint8.
        ext: file extension naming the format (``.png`` advised).

    Raises:
        ValueError: wrong shape, or a format OpenCV cannot write.
    """
    hwc = _to_hwc_uint8(image)
    if hwc.shape[2] == 3:
        hwc = np.ascontiguousarray(hwc[:, :, ::-1])  # RGB -> BGR for OpenCV
    try:
        ok, buf = cv2.imencode(ext, hwc)
    except cv2.error:
        ok = False
    if not ok:
        raise ValueError(f"cannot encode an image as {ext!r}")
    return buf.tobytes()


def write_image(path: str | os.PathLike, image: Tensor | np.ndarray) -> None:
    """Write an image in [0, 1] as an 8-bit file (format from the extension; PNG advised).

    The file is written under a temporary name and renamed into place, so an interrupted
    write leaves no partial file.

    Args:
        path: destination; parent folders are created.
        image: (3, H, W) RGB, or (1, H, W) / (H, W) gray, floats in [0, 1] (stored as
            ``round(clamp(x, 0, 1) * 255)``, NaN as 0) or uint8.

    Raises:
        ValueError: wrong shape, or an extension OpenCV cannot write.
        OSError: the file cannot be written.
    """
    path = Path(path)
    data = encode_image(image, path.suffix or ".png")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.part")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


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
        DatasetError: no LiDAR file, an unreadable one, or a size mismatch (naming it).
    """
    lidar_dir = Path(lidar_dir)
    candidates = [lidar_dir / f"{name}.png", lidar_dir / f"{name}.npy"]
    path = next((p for p in candidates if p.is_file()), None)
    if path is None:
        raise DatasetError(
            f"no LiDAR intensity for {name!r}: expected {candidates[0]} (16-bit PNG) "
            f"or {candidates[1]}"
        )
    mask_path = lidar_dir.parent / "mask" / f"{name}.png"
    lidar = read_lidar(path)
    mask = read_mask(mask_path) if mask_path.is_file() else lidar > 0
    for what, p, arr in (("LiDAR map", path, lidar), ("mask", mask_path, mask)):
        if arr.shape != tuple(size):
            raise DatasetError(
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
    inputs: Iterable[str | os.PathLike],
    skip_outputs_in: str | os.PathLike | None = None,
    on_skip: Callable[[Path, str], None] | None = None,
) -> list[Path]:
    """Expand files and folders into the list of files to decompose.

    A folder contributes its files with an extension in :data:`IMAGE_EXTENSIONS` -- the
    extensions the dataset loaders read (png, jpg, jpeg, webp, bmp, tif, tiff),
    case-insensitive -- sorted by name, non-recursive. A file named explicitly is kept
    whatever its extension (reading it reports a problem); a missing path is kept too, so
    that it is reported as a failure. Duplicates are dropped.

    Args:
        inputs: files and folders.
        skip_outputs_in: when a listed folder is this one (the output folder), its
            ``*_albedo`` / ``*_shade`` / ``*_side`` files are skipped, so a rerun does not
            decompose earlier results.
        on_skip: called with ``(path, reason)`` for each entry of a listed folder that is
            left out: a file of another type, a sub-folder, an earlier output. Hidden
            entries (``.name``) are left out silently.
    """
    skip = Path(skip_outputs_in).resolve() if skip_outputs_in is not None else None
    out: list[Path] = []
    seen: set[Path] = set()
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            is_out = skip is not None and p.resolve() == skip
            files = []
            for c in sorted(p.iterdir(), key=lambda c: c.name):
                reason = None
                if c.name.startswith("."):
                    continue
                if c.is_dir():
                    reason = "a folder (folders are not searched recursively)"
                elif c.suffix.lower() not in IMAGE_EXTENSIONS:
                    reason = f"not an image file ({c.suffix or 'no extension'})"
                elif is_out and _looks_like_output(c):
                    reason = "an output of an earlier run"
                if reason is None:
                    files.append(c)
                elif on_skip is not None:
                    on_skip(c, reason)
        else:
            files = [p]
        for f in files:
            key = f.resolve()
            if key not in seen:
                seen.add(key)
                out.append(f)
    return out
