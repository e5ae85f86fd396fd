"""Import KITTI-format drives (image + Velodyne + calibration) into the paired layout.

Input (the KITTI object-benchmark layout)::

    <root>/image_2/<id>.png     left colour image
    <root>/velodyne/<id>.bin    float32 records (x, y, z, reflectance in [0, 1])
    <root>/calib/<id>.txt       P2 (3 x 4), R0_rect (3 x 3), Tr_velo_to_cam (3 x 4)

Each scan is projected with ``uvw = P2 . R0_rect . Tr_velo_to_cam . [x y z 1]^T``; points
with a rectified-camera depth > 0.1 m land on pixel ``(floor(u / w), floor(v / w))`` if that
lies inside the image, and where several points hit one pixel the nearest wins. An HDL-64
scan covers about 4 % of the image's pixels. Output: ``image/<id>.png`` (the original
file, copied), ``lidar/<id>.png`` (16-bit, reflectance x 65535), ``mask/<id>.png`` (255 where
a point landed; written explicitly because a reflectance of exactly 0 would otherwise read
as "no return") and ``splits/train.txt``. No ``splits/test.txt`` is written: evaluation
treats every image as test when that file is missing.

Nothing is left half-written: a frame's files are all computed before any is written, each
file is written under a temporary name and renamed into place, and ``splits/train.txt``
is rewritten even when a bad frame stops the import, so the frames before it form a
complete dataset.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from liet.data.errors import DatasetError
from liet.data.io import IMAGE_EXTENSIONS, list_files, read_image, write_lidar, write_mask

__all__ = [
    "KittiCalib",
    "prepare_kitti",
    "project_velodyne",
    "read_kitti_calib",
    "read_velodyne",
    "write_train_split",
]

_CALIB_SHAPES = {"P2": (3, 4), "R0_rect": (3, 3), "Tr_velo_to_cam": (3, 4)}


@dataclass(frozen=True)
class KittiCalib:
    """The matrices of a KITTI ``calib/<id>.txt`` needed for the left colour camera."""

    P2: np.ndarray  # (3, 4) projection of the rectified camera 2
    R0_rect: np.ndarray  # (3, 3) rectifying rotation
    Tr_velo_to_cam: np.ndarray  # (3, 4) Velodyne -> camera 0

    def velo_to_rect(self) -> np.ndarray:
        """(4, 4) Velodyne -> rectified camera coordinates."""
        r0 = np.eye(4)
        r0[:3, :3] = self.R0_rect
        tr = np.eye(4)
        tr[:3, :] = self.Tr_velo_to_cam
        return r0 @ tr


def read_kitti_calib(path: str | os.PathLike) -> KittiCalib:
    """Parse a KITTI calibration file (``key: v1 v2 ...`` lines; other keys are ignored).

    Raises:
        DatasetError: missing file, missing key or wrong number of values.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"calibration file not found: {path}")
    values: dict[str, np.ndarray] = {}
    for line in path.read_text().splitlines():
        if ":" not in line:
            continue
        key, rest = line.split(":", 1)
        key = key.strip()
        if key in _CALIB_SHAPES:
            try:
                values[key] = np.array([float(v) for v in rest.split()], np.float64)
            except ValueError as e:
                raise DatasetError(f"{path}: bad number in {key}: {e}") from e
    mats = {}
    for key, shape in _CALIB_SHAPES.items():
        if key not in values:
            raise DatasetError(f"{path}: no {key} line")
        if values[key].size != shape[0] * shape[1]:
            raise DatasetError(
                f"{path}: {key} needs {shape[0] * shape[1]} values, got {values[key].size}"
            )
        mats[key] = values[key].reshape(shape)
    return KittiCalib(**mats)


def read_velodyne(path: str | os.PathLike) -> np.ndarray:
    """Read a Velodyne scan: (N, 4) float32 rows (x, y, z, reflectance).

    Raises:
        DatasetError: missing file or a size that is not a multiple of 16 bytes.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"Velodyne scan not found: {path}")
    raw = np.fromfile(path, dtype=np.float32)
    if raw.size % 4:
        raise DatasetError(
            f"{path}: size {path.stat().st_size} bytes is not a multiple of 16 (x, y, z, r float32)"
        )
    return raw.reshape(-1, 4)


def project_velodyne(
    points: np.ndarray, calib: KittiCalib, image_size: tuple[int, int], min_depth: float = 0.1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project a scan into the left colour image; the nearest point wins each pixel.

    Args:
        points: (N, 4) x, y, z (metres, Velodyne frame), reflectance in [0, 1].
        calib: the frame's calibration.
        image_size: (H, W).
        min_depth: keep points with rectified camera depth above this (metres).

    Returns:
        intensity (H, W) float32 in [0, 1] (0 where no point), mask (H, W) bool,
        depth (H, W) float32 (camera depth in metres, 0 where no point).
    """
    h, w = image_size
    points = np.asarray(points, np.float64)
    finite = np.isfinite(points).all(1)
    points = points[finite]
    xyz1 = np.concatenate([points[:, :3], np.ones((len(points), 1))], 1)
    rect = xyz1 @ calib.velo_to_rect().T  # (N, 4)
    depth = rect[:, 2]
    front = depth > min_depth
    rect, depth, refl = rect[front], depth[front], points[front, 3]
    uvw = rect @ calib.P2.T  # (N, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.floor(uvw[:, 0] / uvw[:, 2])
        v = np.floor(uvw[:, 1] / uvw[:, 2])
    inside = (uvw[:, 2] > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    u, v, depth, refl = (
        u[inside].astype(np.int64),
        v[inside].astype(np.int64),
        depth[inside],
        refl[inside],
    )
    flat = v * w + u
    order = np.lexsort((depth, flat))  # by pixel, then nearest first
    flat, depth, refl = flat[order], depth[order], refl[order]
    first = np.ones(flat.size, bool)
    first[1:] = flat[1:] != flat[:-1]
    flat, depth, refl = flat[first], depth[first], refl[first]
    intensity = np.zeros(h * w, np.float32)
    mask = np.zeros(h * w, bool)
    dmap = np.zeros(h * w, np.float32)
    intensity[flat] = np.clip(refl, 0.0, 1.0)
    mask[flat] = True
    dmap[flat] = depth
    return intensity.reshape(h, w), mask.reshape(h, w), dmap.reshape(h, w)


def _convert_frame(
    root: Path, frame: str, images: dict[str, Path]
) -> tuple[Path, np.ndarray, np.ndarray]:
    """Read and project one frame: ``(image path, intensity, mask)``; writes nothing."""
    if frame not in images:
        raise DatasetError(
            f"KITTI frame {frame!r}: image {root / 'image_2' / (frame + '.png')} not found"
        )
    image_path = images[frame]
    h, w = read_image(image_path).shape[:2]
    calib = read_kitti_calib(root / "calib" / f"{frame}.txt")
    points = read_velodyne(root / "velodyne" / f"{frame}.bin")
    intensity, mask, _ = project_velodyne(points, calib, (h, w))
    return image_path, intensity, mask


def _replace(tmp: Path, final: Path) -> None:
    try:
        os.replace(tmp, final)
    finally:
        tmp.unlink(missing_ok=True)


def _write_frame(
    out: Path, frame: str, image_path: Path, intensity: np.ndarray, mask: np.ndarray
) -> None:
    """Write one frame's image, LiDAR map and mask, each renamed into place when complete."""
    targets = {
        "lidar": out / "lidar" / f"{frame}.png",
        "mask": out / "mask" / f"{frame}.png",
        "image": out / "image" / image_path.name,
    }
    tmp = {k: p.with_name(f".{p.stem}.part{p.suffix}") for k, p in targets.items()}
    try:
        write_lidar(tmp["lidar"], intensity)
        write_mask(tmp["mask"], mask)
        tmp["image"].parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(image_path, tmp["image"])
        for k in ("lidar", "mask", "image"):  # the image last: it makes the frame count
            _replace(tmp[k], targets[k])
    finally:
        for p in tmp.values():
            p.unlink(missing_ok=True)


def write_train_split(out: str | os.PathLike) -> list[str]:
    """Write ``<out>/splits/train.txt`` listing every image of ``<out>/image`` that has a
    LiDAR map (so several imports into one folder accumulate); returns the names."""
    out = Path(out)
    lidars = list_files(out / "lidar", (".png", ".npy")) if (out / "lidar").is_dir() else {}
    names = sorted(n for n in list_files(out / "image", IMAGE_EXTENSIONS) if n in lidars)
    (out / "splits").mkdir(parents=True, exist_ok=True)
    final = out / "splits" / "train.txt"
    tmp = final.with_name(".train.txt.part")
    tmp.write_text("".join(f"{n}\n" for n in names))
    _replace(tmp, final)
    return names


def prepare_kitti(
    root: str | os.PathLike, out: str | os.PathLike, ids: list[str] | None = None
) -> dict[str, float]:
    """Convert KITTI frames under ``root`` into the paired layout under ``out``.

    Args:
        root: folder with ``image_2/``, ``velodyne/`` and ``calib/``.
        out: output dataset folder (created; existing frames of the same id are replaced).
        ids: frame ids (``"000000"``); default every ``velodyne/*.bin``.

    Returns:
        ``{id: covered pixel fraction}`` for the frames written.

    Raises:
        DatasetError: missing folders or files (named), unreadable scans or calibrations.
            A bad frame stops the import; the frames before it are complete and listed in
            ``splits/train.txt``, the bad one left nothing behind, and the message says so.
    """
    root, out = Path(root), Path(out)
    for sub in ("image_2", "velodyne", "calib"):
        if not (root / sub).is_dir():
            raise DatasetError(f"KITTI folder {root} has no {sub}/")
    images = list_files(root / "image_2", IMAGE_EXTENSIONS)
    if ids is None:
        ids = sorted(p.stem for p in (root / "velodyne").glob("*.bin"))
        if not ids:
            raise DatasetError(f"no Velodyne scans in {root / 'velodyne'}")
    coverage: dict[str, float] = {}
    try:
        for frame in map(str, ids):
            try:
                image_path, intensity, mask = _convert_frame(root, frame, images)
            except DatasetError as e:
                if not coverage:
                    raise
                raise DatasetError(
                    f"{e} (stopped at frame {frame}; the {len(coverage)} frame(s) before it "
                    f"are complete in {out} and listed in splits/train.txt)"
                ) from e
            _write_frame(out, frame, image_path, intensity, mask)
            coverage[frame] = float(mask.mean())
    finally:
        if coverage:
            write_train_split(out)
    return coverage
