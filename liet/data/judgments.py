"""Human reflectance judgments: NTT-IID CSV and IIW JSON, one type for both.

A judgment compares the albedo at two points of an image: point A (IIW: point 1) is
darker, point B (point 2) is darker, or both are about equal (E); it carries a confidence
weight ``w > 0`` (docs/evaluation.md).

Encodings used throughout :mod:`liet.data.judgments` and :mod:`liet.eval`:

- labels are ``int8`` codes: ``1`` = point A / 1 darker, ``2`` = point B / 2 darker,
  ``0`` = about equal (E) -- see :data:`LABEL_E`, :data:`LABEL_A`, :data:`LABEL_B`;
- points are stored as *normalised* coordinates ``(row, col)`` in [0, 1), one pixel
  centre ``(r + 0.5) / rows``; at a resolution ``(height, width)`` a point maps to the
  pixel ``[int(row * height), int(col * width)]`` (the IIW rule, exact at the reference
  size). A CSV read with ``reference_size=None`` instead keeps its integer pixel
  indices, which are then used as given at any requested size (bounds-checked).

Sources:

- NTT-IID CSV ``FileName,Ax,Ay,Bx,By,darker,weight`` (header required, columns in any
  order); **x = ROW, y = COLUMN**, in pixels of the annotated images; ``darker`` in
  {A, B, E} (1 / 2 accepted). Which image size the pixels refer to is worked out from the
  file's dataset folder unless given (see :func:`load_csv`): the size the folder's
  ``VERSION.json`` declares, NTT-IID's 500 x 600 for NTT-IID's own files, else the sizes
  of the folder's images -- never NTT-IID's size for another dataset.
- IIW JSON ``<id>.json`` with ``intrinsic_points`` (x = column / width, y = row / height,
  in [0, 1)) and ``intrinsic_comparisons`` (``darker`` "1" / "2" / "E", weight
  ``darker_score``); comparisons with a non-opaque point are dropped.

Judgments with a weight ``<= 0`` (including ``-0.0``) are dropped on load.

Set names: a dataset's natural set is ``judgments/all.csv`` ("all"); its class-balanced
subset is ``judgments/balanced.csv`` ("balanced"), for which NTT-IID's own file name
``extracted.csv`` is accepted as an alias (:data:`JUDGMENT_SETS`).

Example:
    >>> import numpy as np
    >>> j = ImageJudgments.from_pixels("img", [[10, 20]], [[30, 40]], [LABEL_A], [0.5],
    ...                                reference_size=(100, 200))
    >>> j.pixels(100, 200)
    (array([10]), array([20]), array([30]), array([40]))
    >>> j.pixels(50, 100)   # half resolution
    (array([5]), array([10]), array([15]), array([20]))
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from liet.data.io import IMAGE_EXTENSIONS, read_dataset_declaration, read_image

__all__ = [
    "LABEL_E",
    "LABEL_A",
    "LABEL_B",
    "JUDGMENT_SETS",
    "NTT_IID_SIZE",
    "ImageJudgments",
    "Judgments",
    "JudgmentFormatError",
    "load_judgments",
    "load_csv",
    "load_iiw_json",
    "write_csv",
]

LABEL_E = 0
"""Label code: the two points have about equal albedo."""
LABEL_A = 1
"""Label code: point A (IIW point 1) is darker."""
LABEL_B = 2
"""Label code: point B (IIW point 2) is darker."""

NTT_IID_SIZE: tuple[int, int] = (500, 600)
"""(rows, columns) of the NTT-IID images, the reference of their CSV coordinates."""

JUDGMENT_SETS: dict[str, tuple[str, ...]] = {
    "all": ("all.csv",),
    "balanced": ("balanced.csv", "extracted.csv"),
}
"""A dataset's judgment sets: set name -> file names in ``<root>/judgments/``, first found
wins. ``extracted.csv`` is NTT-IID's name of its class-balanced ("randomly sampled") set."""

# NTT-IID image names: a 2-digit scene number and a capture time stamp, 01_2021011409272139.
_NTT_IID_NAME = re.compile(r"^\d{2}_\d{12,}$")

ReferenceSize = tuple[int, int] | Mapping[str, tuple[int, int]] | str | None

_CSV_COLUMNS = ("FileName", "Ax", "Ay", "Bx", "By", "darker", "weight")
_LABEL_CODES = {"A": LABEL_A, "1": LABEL_A, "B": LABEL_B, "2": LABEL_B, "E": LABEL_E}
_LABEL_NAMES = {LABEL_A: "A", LABEL_B: "B", LABEL_E: "E"}


class JudgmentFormatError(ValueError):
    """A judgment file is malformed; the message names the file and the line or key."""


@dataclass(frozen=True, eq=False)
class ImageJudgments:
    """The judgments of one image, as parallel numpy arrays.

    Attributes:
        name: the image name (file stem).
        points_a: (N, 2) float64 ``(row, col)`` of point A / 1; normalised in [0, 1)
            when :attr:`normalized`, else integer pixel indices stored as floats.
        points_b: (N, 2) float64, point B / 2, likewise.
        labels: (N,) int8 codes (:data:`LABEL_A`, :data:`LABEL_B`, :data:`LABEL_E`).
        weights: (N,) float64, all > 0.
        normalized: whether the points are normalised (else pixels of the image as given).
    """

    name: str
    points_a: np.ndarray
    points_b: np.ndarray
    labels: np.ndarray
    weights: np.ndarray
    normalized: bool = True

    def __post_init__(self) -> None:
        n = len(self.labels)
        for field, arr, shape in (
            ("points_a", self.points_a, (n, 2)),
            ("points_b", self.points_b, (n, 2)),
            ("weights", self.weights, (n,)),
        ):
            if arr.shape != shape:
                raise ValueError(f"{self.name}: {field} must have shape {shape}, got {arr.shape}")

    @classmethod
    def from_pixels(
        cls,
        name: str,
        points_a: Any,
        points_b: Any,
        labels: Any,
        weights: Any,
        reference_size: tuple[int, int] | None = None,
    ) -> ImageJudgments:
        """Build from integer ``(row, col)`` pixel coordinates.

        Args:
            name: image name.
            points_a, points_b: (N, 2) ``(row, col)`` pixel indices.
            labels: (N,) label codes (0 = E, 1 = A darker, 2 = B darker).
            weights: (N,) weights; entries ``<= 0`` are dropped.
            reference_size: ``(rows, cols)`` of the image the pixels refer to; ``None``
                keeps them as pixels of the image as given (no rescaling).
        """
        pa = np.asarray(points_a, dtype=np.float64).reshape(-1, 2)
        pb = np.asarray(points_b, dtype=np.float64).reshape(-1, 2)
        lab = np.asarray(labels, dtype=np.int8).reshape(-1)
        w = np.asarray(weights, dtype=np.float64).reshape(-1)
        if not np.isin(lab, (LABEL_E, LABEL_A, LABEL_B)).all():
            raise ValueError(f"{name}: labels must be 0 (E), 1 (A) or 2 (B)")
        keep = w > 0
        pa, pb, lab, w = pa[keep], pb[keep], lab[keep], w[keep]
        if reference_size is not None:
            ref = np.asarray(reference_size, dtype=np.float64)
            pa, pb = (pa + 0.5) / ref, (pb + 0.5) / ref
        return cls(name, pa, pb, lab, w, normalized=reference_size is not None)

    def __len__(self) -> int:
        return len(self.labels)

    def pixels(self, height: int, width: int) -> tuple[np.ndarray, ...]:
        """Pixel indices of both points at a resolution of ``height`` x ``width``.

        Returns:
            ``(rows_a, cols_a, rows_b, cols_b)``, each (N,) int64, inside the image.

        Raises:
            ValueError: un-normalised (pixel) coordinates outside ``height`` x ``width``.
        """
        if self.normalized:
            size = np.array([height, width], dtype=np.float64)
            pa = np.floor(self.points_a * size).astype(np.int64)
            pb = np.floor(self.points_b * size).astype(np.int64)
            hi = np.array([height - 1, width - 1])
            pa, pb = np.clip(pa, 0, hi), np.clip(pb, 0, hi)
        else:
            pa, pb = self.points_a.astype(np.int64), self.points_b.astype(np.int64)
            for p in (pa, pb):
                if len(p) and (p.min() < 0 or p[:, 0].max() >= height or p[:, 1].max() >= width):
                    raise ValueError(
                        f"judgments of {self.name!r} have pixel coordinates up to "
                        f"(row {int(p[:, 0].max())}, col {int(p[:, 1].max())}) outside the "
                        f"{height} x {width} albedo; load them with the reference_size "
                        "of the annotated images to rescale"
                    )
        return pa[:, 0], pa[:, 1], pb[:, 0], pb[:, 1]

    def subset(self, keep: np.ndarray) -> ImageJudgments:
        """The judgments selected by the boolean or index array ``keep``."""
        return ImageJudgments(
            self.name,
            self.points_a[keep],
            self.points_b[keep],
            self.labels[keep],
            self.weights[keep],
            self.normalized,
        )


class Judgments(Mapping[str, ImageJudgments]):
    """A judgment set: image name -> :class:`ImageJudgments` (a read-only mapping).

    Args:
        images: the per-image judgments (images without any valid judgment are dropped).
        source: where the set was read from (for messages).
        encoding: how the dataset the judgments belong to stores its 8-bit images
            (``"gamma"``, ``"srgb"``, ``"linear"``), as its folder declares; ``None`` when
            nothing is declared. :func:`liet.eval.evaluate` reads albedos with it by default.
        reference: how the point coordinates were resolved (for messages), e.g.
            ``"declared image size 240 x 320"``.
    """

    def __init__(
        self,
        images: Sequence[ImageJudgments] | Mapping[str, ImageJudgments],
        source: str = "",
        *,
        encoding: str | None = None,
        reference: str = "",
    ) -> None:
        items = images.values() if isinstance(images, Mapping) else images
        self._images: dict[str, ImageJudgments] = {}
        for j in items:
            if j.name in self._images:
                raise ValueError(f"duplicate image {j.name!r} in judgment set {source!r}")
            if len(j):
                self._images[j.name] = j
        self.source = source
        self.encoding = encoding
        self.reference = reference

    def restrict(self, names: Iterator[str] | Sequence[str] | set[str]) -> Judgments:
        """The judgments of the images in ``names`` only (same source and metadata)."""
        keep = set(names)
        return Judgments(
            [j for n, j in self._images.items() if n in keep],
            source=self.source,
            encoding=self.encoding,
            reference=self.reference,
        )

    def __getitem__(self, name: str) -> ImageJudgments:
        try:
            return self._images[name]
        except KeyError:
            raise KeyError(
                f"no judgments for image {name!r} in {self.source or 'the set'}"
            ) from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._images)

    def __len__(self) -> int:
        return len(self._images)

    @property
    def names(self) -> list[str]:
        """Sorted image names."""
        return sorted(self._images)

    @property
    def num_judgments(self) -> int:
        """Total number of (valid) judgments over all images."""
        return sum(len(j) for j in self._images.values())

    def pixels(self, name: str, height: int, width: int) -> tuple[np.ndarray, ...]:
        """``self[name].pixels(height, width)``: ``(rows_a, cols_a, rows_b, cols_b)``."""
        return self[name].pixels(height, width)

    def __repr__(self) -> str:
        return f"Judgments({len(self)} images, {self.num_judgments} judgments" + (
            f", from {self.source!r})" if self.source else ")"
        )


def _parse_float(text: str, what: str, where: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise JudgmentFormatError(f"{where}: {what} {text!r} is not a number") from None
    if not math.isfinite(v):
        raise JudgmentFormatError(f"{where}: {what} {text!r} is not finite")
    return v


def dataset_folder(path: str | os.PathLike) -> Path:
    """The dataset folder a judgment file belongs to: ``<root>`` of ``<root>/judgments/x.csv``
    (else the file's own folder)."""
    parent = Path(path).resolve().parent
    return parent.parent if parent.name == "judgments" else parent


def _image_sizes(folder: Path, names: Sequence[str]) -> dict[str, tuple[int, int]]:
    sizes = {}
    for name in names:
        for ext in IMAGE_EXTENSIONS:
            p = folder / f"{name}{ext}"
            if p.is_file():
                sizes[name] = tuple(read_image(p).shape[:2])
                break
    return sizes


def resolve_reference(
    path: str | os.PathLike, names: Sequence[str], dataset_root: str | os.PathLike | None = None
) -> tuple[tuple[int, int] | dict[str, tuple[int, int]] | None, str | None, str]:
    """Which image size the pixel coordinates of the judgment CSV ``path`` refer to.

    ``dataset_root`` is the dataset the judgments belong to (default:
    :func:`dataset_folder` of ``path``, i.e. ``<root>`` of ``<root>/judgments/x.csv``).

    The rule of ``reference_size="auto"``, in order:

    1. the image size the dataset folder declares (:func:`liet.data.io.read_dataset_declaration`;
       the embedded synthetic dataset declares it);
    2. NTT-IID's native 500 x 600 (:data:`NTT_IID_SIZE`) when every image name is an
       NTT-IID name (``01_2021011409272139``: a 2-digit scene, a time stamp) -- and only then;
    3. the size of each judged image found in ``<dataset>/image/``;
    4. otherwise ``None``: the coordinates are pixels of the albedos as given (a point
       outside an albedo is an error when it is scored).

    Returns:
        ``(reference, encoding, description)``: the reference size (one, per image, or
        ``None``), the dataset's declared encoding (or ``None``), and a phrase saying
        which rule applied.
    """
    root = Path(dataset_root) if dataset_root is not None else dataset_folder(path)
    declared = read_dataset_declaration(root)
    encoding = declared["encoding"]
    if declared["image_size"] is not None:
        h, w = declared["image_size"]
        return (h, w), encoding, f"declared image size {h} x {w} ({root / 'VERSION.json'})"
    if names and all(_NTT_IID_NAME.match(n) for n in names):
        h, w = NTT_IID_SIZE
        return NTT_IID_SIZE, encoding, f"NTT-IID's image size {h} x {w}"
    if (root / "image").is_dir():
        sizes = _image_sizes(root / "image", names)
        if sizes:
            return sizes, encoding, f"the sizes of the images in {root / 'image'}"
    return None, encoding, "pixels of the albedos as given"


def load_csv(
    path: str | os.PathLike,
    reference_size: ReferenceSize = "auto",
    dataset_root: str | os.PathLike | None = None,
) -> Judgments:
    """Read an NTT-IID judgment CSV (``FileName,Ax,Ay,Bx,By,darker,weight``).

    Args:
        path: the CSV file.
        reference_size: ``(rows, cols)`` of the annotated images (NTT-IID: 500 x 600), or
            ``{name: (rows, cols)}``, so that points map to the same place at any albedo
            resolution; ``None``: the coordinates are pixels of the albedos as given;
            ``"auto"`` (default): worked out from the file's dataset folder by
            :func:`resolve_reference` (declared size, NTT-IID's size for NTT-IID files
            only, the images' sizes, else as given).
        dataset_root: the dataset folder the judgments belong to, for ``"auto"``
            (default: the file's own, ``<root>`` of ``<root>/judgments/x.csv``).

    Returns:
        The judgments, with the dataset's declared ``encoding`` and a ``reference`` note.

    Raises:
        JudgmentFormatError: a missing column, a non-numeric or out-of-range coordinate,
            an unknown label or a non-finite weight, naming the file and line.
    """
    path = Path(path)
    rows: dict[str, list[tuple[float, float, float, float, int, float]]] = {}
    lines: dict[str, list[int]] = {}
    with open(path, newline="", encoding="utf-8-sig") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            raise JudgmentFormatError(
                f"{path}: empty file (expected a header {','.join(_CSV_COLUMNS)})"
            )
        header = [h.strip() for h in header]
        missing = [c for c in _CSV_COLUMNS if c not in header]
        if missing:
            raise JudgmentFormatError(
                f"{path}, line 1: header {header} lacks column(s) {missing}; "
                f"expected {','.join(_CSV_COLUMNS)}"
            )
        idx = [header.index(c) for c in _CSV_COLUMNS]
        for rec in reader:
            where = f"{path}, line {reader.line_num}"
            if not rec or all(not c.strip() for c in rec):
                continue
            if len(rec) < len(header):
                raise JudgmentFormatError(
                    f"{where}: {len(rec)} field(s), expected {len(header)} ({','.join(header)})"
                )
            name, ax, ay, bx, by, darker, weight = (rec[i].strip() for i in idx)
            if not name:
                raise JudgmentFormatError(f"{where}: empty FileName")
            coords = []
            for what, text in (("Ax", ax), ("Ay", ay), ("Bx", bx), ("By", by)):
                v = _parse_float(text, what, where)
                if v < 0 or v != int(v):
                    raise JudgmentFormatError(f"{where}: {what} = {text!r} is not a pixel index")
                coords.append(v)
            label = _LABEL_CODES.get(darker.upper())
            if label is None:
                raise JudgmentFormatError(f"{where}: darker = {darker!r}, expected A, B or E")
            w = _parse_float(weight, "weight", where)
            if w <= 0:  # includes -0.0
                continue
            rows.setdefault(name, []).append((*coords, label, w))
            lines.setdefault(name, []).append(reader.line_num)

    encoding, note = None, ""
    if isinstance(reference_size, str):
        if reference_size != "auto":
            raise ValueError(f"reference_size must be 'auto', None or (rows, cols), got {reference_size!r}")
        reference_size, encoding, note = resolve_reference(path, list(rows), dataset_root)
    elif reference_size is None:
        note = "pixels of the albedos as given"
    elif not isinstance(reference_size, Mapping):
        reference_size = (int(reference_size[0]), int(reference_size[1]))
        note = f"reference size {reference_size[0]} x {reference_size[1]}"
    images = []
    for name, recs in rows.items():
        a = np.array(recs, dtype=np.float64)
        ref = reference_size.get(name) if isinstance(reference_size, Mapping) else reference_size
        if ref is not None:
            _check_bounds(path, a, lines[name], ref, note)
        images.append(
            ImageJudgments.from_pixels(
                name, a[:, 0:2], a[:, 2:4], a[:, 4].astype(np.int8), a[:, 5], ref
            )
        )
    return Judgments(images, source=str(path), encoding=encoding, reference=note)


def _check_bounds(
    path: Path, a: np.ndarray, lines: list[int], ref: tuple[int, int], note: str
) -> None:
    """Raise naming the first line whose coordinates lie outside the reference image."""
    for col, what in ((0, "Ax"), (1, "Ay"), (2, "Bx"), (3, "By")):
        limit = ref[0] if what.endswith("x") else ref[1]
        bad = np.flatnonzero(a[:, col] >= limit)
        if bad.size:
            k = int(bad[0])
            kind = "row" if what.endswith("x") else "column"
            raise JudgmentFormatError(
                f"{path}, line {lines[k]}: {what} = {int(a[k, col])} is outside the reference "
                f"image ({kind} < {limit}; reference_size={tuple(ref)}, {note or 'given'}; "
                "x is the ROW, y the COLUMN)"
            )


def load_iiw_json(path: str | os.PathLike, name: str | None = None) -> ImageJudgments:
    """Read one IIW judgment file ``<id>.json``.

    Args:
        path: the JSON file.
        name: the image name; default the file stem.

    Returns:
        The image's judgments (comparisons with weight ``<= 0`` or a non-opaque point dropped).

    Raises:
        JudgmentFormatError: invalid JSON, missing keys, unknown point ids or labels,
            coordinates outside [0, 1), naming the file and the offending entry.
    """
    path = Path(path)
    name = name or path.stem
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except json.JSONDecodeError as e:
        raise JudgmentFormatError(f"{path}, line {e.lineno}: invalid JSON: {e.msg}") from None
    if not isinstance(data, dict):
        raise JudgmentFormatError(f"{path}: expected a JSON object")
    for key in ("intrinsic_points", "intrinsic_comparisons"):
        if not isinstance(data.get(key), list):
            raise JudgmentFormatError(f"{path}: missing list {key!r}")
    points: dict[Any, tuple[float, float, bool]] = {}
    for i, p in enumerate(data["intrinsic_points"]):
        where = f"{path}, intrinsic_points[{i}]"
        try:
            pid, x, y = p["id"], p["x"], p["y"]
        except (KeyError, TypeError):
            raise JudgmentFormatError(f"{where}: needs keys 'id', 'x', 'y'") from None
        opaque = bool(p.get("opaque", True))
        x = _parse_float(x, "x", where)
        y = _parse_float(y, "y", where)
        if not (0 <= x < 1 and 0 <= y < 1):
            raise JudgmentFormatError(f"{where}: x = {x}, y = {y} must lie in [0, 1)")
        points[pid] = (y, x, opaque)
    pa, pb, labels, weights = [], [], [], []
    for i, c in enumerate(data["intrinsic_comparisons"]):
        where = f"{path}, intrinsic_comparisons[{i}]"
        try:
            p1, p2, darker = c["point1"], c["point2"], c["darker"]
            score = c["darker_score"]
        except (KeyError, TypeError):
            raise JudgmentFormatError(
                f"{where}: needs keys 'point1', 'point2', 'darker', 'darker_score'"
            ) from None
        if score is None or darker is None:  # unanswered comparison
            continue
        w = _parse_float(score, "darker_score", where)
        for pid in (p1, p2):
            if pid not in points:
                raise JudgmentFormatError(f"{where}: unknown point id {pid!r}")
        label = _LABEL_CODES.get(str(darker).strip().upper())
        if label is None or str(darker).strip().upper() in ("A", "B"):
            raise JudgmentFormatError(f"{where}: darker = {darker!r}, expected '1', '2' or 'E'")
        if w <= 0 or not (points[p1][2] and points[p2][2]):
            continue
        pa.append(points[p1][:2])
        pb.append(points[p2][:2])
        labels.append(label)
        weights.append(w)
    return ImageJudgments(
        name,
        np.array(pa, dtype=np.float64).reshape(-1, 2),
        np.array(pb, dtype=np.float64).reshape(-1, 2),
        np.array(labels, dtype=np.int8),
        np.array(weights, dtype=np.float64),
        normalized=True,
    )


def load_judgments(
    path: str | os.PathLike,
    reference_size: ReferenceSize = "auto",
    dataset_root: str | os.PathLike | None = None,
) -> Judgments:
    """Load a judgment set: an NTT-IID CSV, an IIW JSON file, or a folder of IIW JSON files.

    Args:
        path: ``*.csv`` (NTT-IID format), ``*.json`` (IIW, keyed by its stem), or a folder
            whose ``*.json`` files are IIW judgments keyed by file stem.
        reference_size: for CSV files, the ``(rows, cols)`` the pixel coordinates refer to
            (or ``{name: (rows, cols)}``); ``None`` = pixels of the albedos as given;
            ``"auto"`` (default): from the dataset folder (see :func:`resolve_reference`:
            the declared image size; NTT-IID's 500 x 600 only for NTT-IID's own files; the
            images' sizes; else as given). Ignored for IIW JSON (normalised coordinates).
        dataset_root: the dataset folder the judgments belong to (its declaration and
            images decide ``"auto"`` and the encoding); default the file's own folder,
            ``<root>`` of ``<root>/judgments/x.csv``.

    Returns:
        A :class:`Judgments` mapping image name -> :class:`ImageJudgments`, carrying the
        dataset's declared ``encoding`` (used by :func:`liet.eval.evaluate` by default).

    Example:
        >>> import os, tempfile
        >>> d = tempfile.mkdtemp()
        >>> p = os.path.join(d, "all.csv")
        >>> _ = open(p, "w").write("FileName,Ax,Ay,Bx,By,darker,weight\\nimg,3,4,5,6,A,1.0\\n")
        >>> j = load_judgments(p)    # no dataset declaration, no images: pixels as given
        >>> j.pixels("img", 10, 10), j.reference
        ((array([3]), array([4]), array([5]), array([6])), 'pixels of the albedos as given')
    """
    path = Path(path)
    if path.is_dir():
        files = sorted(path.glob("*.json"))
        if not files:
            raise FileNotFoundError(
                f"{path}: no IIW *.json judgment files in this folder (for an NTT-IID "
                "folder pass the CSV file itself, e.g. judgments/all.csv)"
            )
        return Judgments([load_iiw_json(f) for f in files], source=str(path),
                         encoding=_declared_encoding(path, dataset_root))
    if not path.exists():
        raise FileNotFoundError(f"judgment file {path} does not exist")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return load_csv(path, reference_size, dataset_root)
    if suffix == ".json":
        return Judgments([load_iiw_json(path)], source=str(path),
                         encoding=_declared_encoding(path, dataset_root))
    raise JudgmentFormatError(f"{path}: unknown judgment format (expected .csv, .json or a folder)")


def _declared_encoding(path: Path, dataset_root: str | os.PathLike | None) -> str | None:
    if dataset_root is None:
        dataset_root = dataset_folder(path / "x" if path.is_dir() else path)
    return read_dataset_declaration(dataset_root)["encoding"]


def write_csv(
    judgments: Judgments,
    path: str | os.PathLike,
    size: Mapping[str, tuple[int, int]] | tuple[int, int] | None = None,
) -> None:
    """Write a judgment set as an NTT-IID CSV (x = ROW, y = COLUMN).

    Args:
        judgments: the set.
        path: output file.
        size: ``(rows, cols)`` to resolve normalised points at (one size for all images,
            or per image name); required unless all points are already pixels.
    """
    with open(path, "w", newline="", encoding="utf-8") as f:
        out = csv.writer(f)
        out.writerow(_CSV_COLUMNS)
        for name in judgments.names:
            j = judgments[name]
            if j.normalized:
                if size is None:
                    raise ValueError(f"write_csv needs a size to resolve the points of {name!r}")
                h, w = size[name] if isinstance(size, Mapping) else size
            else:
                h, w = 1 << 30, 1 << 30
            ra, ca, rb, cb = j.pixels(h, w)
            for k in range(len(j)):
                out.writerow(
                    [
                        name,
                        ra[k],
                        ca[k],
                        rb[k],
                        cb[k],
                        _LABEL_NAMES[int(j.labels[k])],
                        repr(float(j.weights[k])),
                    ]
                )
