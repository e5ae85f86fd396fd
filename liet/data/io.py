"""Reading and writing the files of the dataset layouts (docs/data.md).

All readers return numpy arrays in HWC / HW order and raise :class:`DatasetError`
naming the file on any problem. Value conventions:

- images: the stored (gamma-encoded) values scaled to [0, 1]: 8-bit / 255, 16-bit / 65535.
  No linearisation is applied. Gray images are repeated to 3 channels, an alpha channel
  is dropped, and an EXIF orientation tag (JPEG, WebP, TIFF) is applied, so the pixels are
  upright as image viewers show them. Paths may hold any characters (the bytes are read
  by numpy and decoded by OpenCV).
- LiDAR intensity: a one-channel 16-bit PNG (value / 65535) or a float ``.npy`` map with
  values in [0, 1]; 0 in a PNG means "no return" unless a mask file says otherwise.
- masks: a one-channel 8-bit PNG, nonzero (255) = valid.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from liet.data.errors import DatasetError

__all__ = [
    "IMAGE_EXTENSIONS",
    "LIDAR_EXTENSIONS",
    "list_files",
    "read_dataset_declaration",
    "read_image",
    "read_lidar",
    "read_mask",
    "write_image",
    "write_lidar",
    "write_mask",
]

#: File extensions accepted for RGB images (lower case).
IMAGE_EXTENSIONS: tuple[str, ...] = (".png", ".jpg", ".jpeg", ".webp", ".bmp", ".tif", ".tiff")
#: File extensions accepted for LiDAR intensity maps.
LIDAR_EXTENSIONS: tuple[str, ...] = (".png", ".npy")


def list_files(folder: str | os.PathLike, extensions: tuple[str, ...]) -> dict[str, Path]:
    """Map file stem -> path for the files of ``folder`` with one of ``extensions``.

    Hidden files are ignored; extensions match case-insensitively.

    Raises:
        DatasetError: the folder does not exist, or two files share a stem
            (e.g. ``a.png`` and ``a.jpg``), which would make a name ambiguous.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise DatasetError(f"folder not found: {folder}")
    out: dict[str, Path] = {}
    for entry in sorted(os.scandir(folder), key=lambda e: e.name):
        if entry.name.startswith(".") or not entry.is_file():
            continue
        path = Path(entry.path)
        if path.suffix.lower() not in extensions:
            continue
        if path.stem in out:
            raise DatasetError(
                f"two files named {path.stem!r} in {folder}: {out[path.stem].name}, {path.name}"
            )
        out[path.stem] = path
    return out


def _imread(path: Path, flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray:
    """Decode ``path`` with OpenCV; ``DatasetError`` naming the file on any problem."""
    if not path.exists():
        raise DatasetError(f"file not found: {path}")
    if not path.is_file():
        raise DatasetError(f"{path}: not a file")
    try:
        # np.fromfile + imdecode: paths with non-ASCII characters work on every platform
        data = np.fromfile(str(path), dtype=np.uint8)
        arr = cv2.imdecode(data, flags) if data.size else None
    except (OSError, cv2.error) as e:
        raise DatasetError(f"cannot read {path}: {e}") from e
    if arr is None or arr.size == 0:
        raise DatasetError(
            f"cannot read {path}: not a readable image (corrupt, empty or unsupported format)"
        )
    return arr


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Read an RGB image as float32 (H, W, 3) in [0, 1] (stored values, not linearised).

    8-bit files are divided by 255 and 16-bit files by 65535; gray images are repeated to
    three channels, an alpha channel is dropped (not composited), and an EXIF orientation
    tag is applied (the array is upright as viewers show the photo). The one image reader
    of liet: datasets, evaluation, ``liet decompose`` and ``liet iqa`` all use it
    (``torch.from_numpy(read_image(p)).permute(2, 0, 1)`` gives the (3, H, W) tensor).

    Raises:
        DatasetError: missing, unreadable or corrupt file, or an unsupported sample type
            (e.g. float TIFF); the message names the file.

    Example:
        >>> import os, tempfile
        >>> import numpy as np
        >>> p = os.path.join(tempfile.mkdtemp(), "x.png")
        >>> write_image(p, np.full((5, 7, 3), 0.5))
        >>> x = read_image(p)
        >>> x.shape, x.dtype, round(float(x.mean()), 3)
        ((5, 7, 3), dtype('float32'), 0.502)
    """
    path = Path(path)
    # ANYDEPTH keeps 16 bit, ANYCOLOR keeps gray as one channel and drops alpha; unlike
    # IMREAD_UNCHANGED both honour the EXIF orientation tag.
    arr = _imread(path, cv2.IMREAD_ANYDEPTH | cv2.IMREAD_ANYCOLOR)
    if arr.dtype == np.uint8:
        scale = 255.0
    elif arr.dtype == np.uint16:
        scale = 65535.0
    else:
        raise DatasetError(f"{path}: unsupported image sample type {arr.dtype} (need 8 or 16 bit)")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim == 2:
        arr = np.repeat(arr[:, :, None], 3, axis=2)
    elif arr.ndim == 3 and arr.shape[2] in (3, 4):  # BGR(A) -> RGB
        arr = arr[:, :, 2::-1]
    else:
        raise DatasetError(f"{path}: unsupported image shape {arr.shape} (need gray, RGB or RGBA)")
    return np.ascontiguousarray(arr, dtype=np.float32) / np.float32(scale)


def read_lidar(path: str | os.PathLike) -> np.ndarray:
    """Read a LiDAR intensity map as float32 (H, W) in [0, 1].

    A ``.png`` must be one-channel 16-bit (intensity = value / 65535); a ``.npy`` must hold
    a finite floating-point (H, W) or (1, H, W) / (H, W, 1) array with values in [0, 1].

    Raises:
        DatasetError: missing or corrupt file, wrong bit depth or channel count, NaN or
            infinite values, values outside [0, 1].
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npy":
        if not path.is_file():
            raise DatasetError(f"file not found: {path}")
        try:
            arr = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError) as e:
            raise DatasetError(f"cannot read {path}: {e}") from e
        if not isinstance(arr, np.ndarray) or not np.issubdtype(arr.dtype, np.floating):
            raise DatasetError(
                f"{path}: a LiDAR .npy map must hold floats in [0, 1], "
                f"got dtype {getattr(arr, 'dtype', None)}"
            )
        if arr.ndim == 3 and 1 in (arr.shape[0], arr.shape[2]):
            arr = arr.reshape(arr.shape[1:] if arr.shape[0] == 1 else arr.shape[:2])
        if arr.ndim != 2:
            raise DatasetError(
                f"{path}: a LiDAR map must be one channel (H, W), got shape {arr.shape}"
            )
        arr = arr.astype(np.float32, copy=False)
        if not np.isfinite(arr).all():
            raise DatasetError(f"{path}: LiDAR intensity holds NaN or infinite values")
        lo, hi = float(arr.min()), float(arr.max())
        if lo < 0.0 or hi > 1.0:
            raise DatasetError(
                f"{path}: LiDAR intensity must lie in [0, 1], found [{lo:.4g}, {hi:.4g}]"
            )
        return np.ascontiguousarray(arr)
    if suffix != ".png":
        raise DatasetError(f"{path}: a LiDAR map must be a 16-bit .png or a float .npy file")
    arr = _imread(path)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim != 2:
        raise DatasetError(f"{path}: a LiDAR PNG must have one channel, got shape {arr.shape}")
    if arr.dtype != np.uint16:
        raise DatasetError(f"{path}: a LiDAR PNG must be 16-bit, got {arr.dtype}")
    return arr.astype(np.float32) / np.float32(65535.0)


def read_mask(path: str | os.PathLike) -> np.ndarray:
    """Read a validity / shadow mask as bool (H, W): nonzero (255) = True.

    Raises:
        DatasetError: missing or corrupt file, more than one channel, not 8-bit.
    """
    path = Path(path)
    arr = _imread(path)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim != 2:
        raise DatasetError(f"{path}: a mask must have one channel, got shape {arr.shape}")
    if arr.dtype != np.uint8:
        raise DatasetError(f"{path}: a mask must be 8-bit, got {arr.dtype}")
    return arr > 0


def _imwrite(path: Path, arr: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), arr):
        raise DatasetError(f"cannot write {path}")


def write_image(path: str | os.PathLike, rgb: np.ndarray) -> None:
    """Write an RGB image: uint8 (H, W, 3) as is, floats in [0, 1] rounded to 8 bit."""
    if rgb.dtype != np.uint8:
        rgb = np.clip(np.rint(np.asarray(rgb, dtype=np.float32) * 255.0), 0, 255).astype(np.uint8)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"write_image needs (H, W, 3), got {rgb.shape}")
    _imwrite(Path(path), np.ascontiguousarray(rgb[:, :, ::-1]))


def write_lidar(path: str | os.PathLike, intensity: np.ndarray) -> None:
    """Write a LiDAR intensity map (H, W): floats in [0, 1] -> 16-bit PNG (x 65535), or .npy."""
    path = Path(path)
    intensity = np.asarray(intensity)
    if intensity.ndim != 2:
        raise ValueError(f"write_lidar needs (H, W), got {intensity.shape}")
    if path.suffix.lower() == ".npy":
        path.parent.mkdir(parents=True, exist_ok=True)
        np.save(path, intensity.astype(np.float32))
        return
    if intensity.dtype != np.uint16:
        intensity = np.clip(np.rint(intensity.astype(np.float64) * 65535.0), 0, 65535).astype(
            np.uint16
        )
    _imwrite(path, intensity)


def write_mask(path: str | os.PathLike, mask: np.ndarray) -> None:
    """Write a bool / {0, 1} mask (H, W) as an 8-bit PNG with 255 = True."""
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise ValueError(f"write_mask needs (H, W), got {mask.shape}")
    _imwrite(Path(path), np.where(mask > 0, 255, 0).astype(np.uint8))


#: The file in a dataset folder that declares how its files were made.
DECLARATION_FILE = "VERSION.json"


def read_dataset_declaration(root: str | os.PathLike) -> dict[str, Any]:
    """What a dataset folder's ``VERSION.json`` declares about its files.

    Returns a dict with

    - ``"encoding"``: how the 8-bit files encode light -- ``"gamma"`` (pure power 2.2,
      the embedded synthetic dataset), ``"srgb"`` or ``"linear"`` -- or ``None`` when the
      folder declares nothing;
    - ``"image_size"``: ``(rows, cols)`` of every image (the pixels the judgment CSVs refer
      to), or ``None``.

    The embedded synthetic dataset writes ``VERSION.json`` with ``"encoding"`` and its
    ``params`` (``height``, ``width``); other datasets may write ``{"encoding": ...,
    "image_size": [rows, cols]}``. A folder without the file (NTT-IID, a KITTI import)
    declares nothing. An unreadable file counts as absent.
    """
    out: dict[str, Any] = {"encoding": None, "image_size": None}
    try:
        meta = json.loads((Path(root) / DECLARATION_FILE).read_text())
    except (OSError, ValueError):
        return out
    if not isinstance(meta, dict):
        return out
    if isinstance(meta.get("encoding"), str):
        out["encoding"] = meta["encoding"]
    elif meta.get("generator") == "liet.data.synthetic":
        out["encoding"] = "gamma"
    size = meta.get("image_size")
    params = meta.get("params")
    if size is None and isinstance(params, dict) and "height" in params and "width" in params:
        size = (params["height"], params["width"])
    try:
        rows, cols = (int(v) for v in size)  # type: ignore[union-attr]
        out["image_size"] = (rows, cols) if rows > 0 and cols > 0 else None
    except (TypeError, ValueError):
        pass
    return out
