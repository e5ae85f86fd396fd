"""One entry point for scoring albedos: judgments (WHDR, P/R/F) and dense ground truth.

:func:`evaluate` scores predictions held in memory (name -> albedo), and
:func:`evaluate_model` runs a model over a paired dataset folder (docs/data.md) and
scores it. Both go through :class:`Evaluator`, which accumulates image by image so a
whole test set never has to sit in memory. The protocol is docs/evaluation.md.

Result keys (one judgment set; with several sets, e.g. a dataset's ``all`` and
``balanced`` sets, each key is prefixed ``"<set>/"``):

==========================  =====================================================
``whdr``                    pooled over all judgments of the set (the default)
``whdr_per_image``          mean of per-image WHDR (the IIW convention)
``whdr_e``, ``whdr_non_e``  pooled WHDR on the E / on the non-E judgments
``precision``, ``recall``   weighted macro P and R over {A, B, E}
``f_score``                 weighted, mean of per-class F (the default F)
``f_score_hm``              weighted, harmonic mean of macro P and macro R
``*_unweighted``            the same four, each judgment counting 1
``whdr_shadow_edge``        pooled WHDR on pairs straddling a cast-shadow edge
                            (with ``shadow_masks``; ``n_shadow_edge`` pairs)
``n_images``, ``n_judgments``  images / judgments scored
``missing``                 images with judgments but no prediction
                            (``missing_judgments``: their judgments,
                            ``missing_images``: their names)
==========================  =====================================================

Dense keys (unprefixed, means over the images with ground truth):
``si_mse_albedo``, ``si_lmse_albedo``, ``dssim_albedo`` (and ``*_shade`` with shades),
``shadow_leakage`` (pooled over materials of all images), ``n_dense_images``.

Domains: judgments are scored on the *linear* albedo (docs/evaluation.md), so
predictions are decoded with ``encoding`` first (``"linear"``: as given; ``"srgb"``;
``"gamma"``: pure 2.2 power). By default the encoding is the one the judgments' dataset
folder declares (``Judgments.encoding``: ``"gamma"`` for the embedded synthetic data),
else ``"linear"``. Dense metrics compare the decoded prediction with the ground truth
decoded with ``gt_encoding`` (default: the same as ``encoding``).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import cv2
import numpy as np
import torch
from tqdm.auto import tqdm

from liet.data.errors import DatasetError
from liet.data.io import (
    IMAGE_EXTENSIONS,
    LIDAR_EXTENSIONS,
    list_files,
    read_dataset_declaration,
    read_image,
    read_lidar,
    read_mask,
)
from liet.data.judgments import JUDGMENT_SETS, LABEL_E, Judgments, ReferenceSize, load_judgments
from liet.data.paired import read_split
from liet.eval import dense
from liet.eval.whdr import (
    _to_float,
    as_hwc,
    classification_scores,
    confusion_matrix,
    gray_at,
    linearize,
    predict_labels,
)
from liet.runtime import autocast, resolve_device

__all__ = [
    "EvalBatch",
    "Evaluator",
    "NothingToScoreError",
    "Scorer",
    "dataset_encoding",
    "evaluate",
    "evaluate_model",
    "find_judgments",
    "list_split",
]


class NothingToScoreError(DatasetError):
    """A dataset folder holds neither judgments nor dense ground truth to score against."""


JudgmentsArg = Judgments | Mapping[str, Judgments] | str | os.PathLike | None


def _as_sets(
    judgments: JudgmentsArg, reference_size: ReferenceSize, dataset_root: Path | None = None
) -> tuple[dict[str, Judgments], bool]:
    """Normalise the judgments argument to ``({set name: Judgments}, prefixed?)``."""
    if judgments is None:
        return {}, False
    if isinstance(judgments, Judgments):
        return {"": judgments}, False
    if isinstance(judgments, (str, os.PathLike)):
        return {"": load_judgments(judgments, reference_size, dataset_root)}, False
    if isinstance(judgments, Mapping):
        sets = {}
        for k, v in judgments.items():
            if not isinstance(v, Judgments):
                v = load_judgments(v, reference_size, dataset_root)
            sets[str(k)] = v
        return sets, True
    raise TypeError(
        f"judgments must be a Judgments, a mapping of them or a path, got {type(judgments)}"
    )


@dataclass
class _SetAccumulator:
    judgments: Judgments
    true: list[np.ndarray] = field(default_factory=list)
    pred: list[np.ndarray] = field(default_factory=list)
    weight: list[np.ndarray] = field(default_factory=list)
    straddle: list[np.ndarray] = field(default_factory=list)
    per_image: list[float] = field(default_factory=list)
    seen: set[str] = field(default_factory=set)
    any_shadow: bool = False


def _mask(x: Any, name: str) -> np.ndarray:
    """(H, W) bool from a mask array or tensor: bool, uint8 > 127, uint16 > 32767, float > 0.5.

    Accepts (H, W), (1, H, W) and (H, W, 1).
    """
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu()
        x = x.numpy() if x.dtype == torch.bool else x.float().numpy()
    a = np.asarray(x)
    if a.ndim == 3 and 1 in (a.shape[0], a.shape[-1]):
        a = a[0] if a.shape[0] == 1 else a[..., 0]
    if a.ndim != 2:
        raise ValueError(f"{name} must have shape (H, W), got {a.shape}")
    if a.dtype == np.bool_:
        return a
    if a.dtype == np.uint8:
        return a > 127
    if a.dtype == np.uint16:
        return a > 32767
    return a.astype(np.float64) > 0.5


def _resize(a: np.ndarray, h: int, w: int) -> np.ndarray:
    """Resize an (H, W, C) float array to (h, w, C) (area when shrinking, else linear)."""
    if a.shape[:2] == (h, w):
        return a
    interp = cv2.INTER_AREA if a.shape[0] > h and a.shape[1] > w else cv2.INTER_LINEAR
    out = cv2.resize(a.astype(np.float32), (w, h), interpolation=interp)
    return out.reshape(h, w, -1)


class Evaluator:
    """Accumulates the scores of predictions one image at a time.

    Args:
        judgments: a :class:`~liet.data.judgments.Judgments` set, a path to load one
            from, a mapping ``{set name: Judgments or path}`` (keys prefixed
            ``"<set>/"``), or ``None`` (dense metrics only).
        delta: the WHDR ratio margin.
        encoding: the predictions' encoding, ``"linear"``, ``"srgb"`` or ``"gamma"``;
            ``None`` (default): the encoding the judgments' dataset declares
            (:attr:`Judgments.encoding`), else ``"linear"``.
        gt_encoding: the ground truth's encoding; default ``encoding``.
        reference_size: CSV reference size when ``judgments`` are paths (default
            ``"auto"``, see :func:`~liet.data.judgments.load_judgments`).
        leakage_levels, leakage_min_pixels, leakage_margin: see
            :func:`liet.eval.dense.shadow_leakage_terms`.
        lmse_window: si-LMSE window as a fraction of the larger side.
        ssim_window: DSSIM window size.

    Example:
        >>> import numpy as np
        >>> from liet.data.judgments import ImageJudgments, Judgments
        >>> j = Judgments([ImageJudgments.from_pixels("a", [[0, 0]], [[0, 1]], [1], [1.0], (1, 2))])
        >>> ev = Evaluator(j)
        >>> ev.add("a", np.array([[[0.2] * 3, [0.9] * 3]]))
        >>> ev.result()["whdr"]
        0.0
    """

    def __init__(
        self,
        judgments: JudgmentsArg = None,
        *,
        delta: float = 0.10,
        encoding: str | None = None,
        gt_encoding: str | None = None,
        reference_size: ReferenceSize = "auto",
        leakage_levels: int = 16,
        leakage_min_pixels: int = 50,
        leakage_margin: int = 2,
        lmse_window: float = 0.10,
        ssim_window: int = 11,
    ) -> None:
        sets, self._prefixed = _as_sets(judgments, reference_size)
        if encoding is None:
            encoding = declared_encoding(sets.values())
        linearize(np.zeros(1), encoding)  # validates the names
        linearize(np.zeros(1), gt_encoding or encoding)
        self._sets = {k: _SetAccumulator(v) for k, v in sets.items()}
        self.delta = delta
        self.encoding = encoding
        self.gt_encoding = gt_encoding or encoding
        self.leakage = {
            "levels": leakage_levels,
            "min_pixels": leakage_min_pixels,
            "margin": leakage_margin,
        }
        self.lmse_window = lmse_window
        self.ssim_window = ssim_window
        self._dense: dict[str, list[float]] = {}
        self._leak = [0.0, 0.0]
        self._n_dense = 0

    def wants(self, name: str) -> bool:
        """Whether any judgment set holds judgments of image ``name``."""
        return any(name in acc.judgments for acc in self._sets.values())

    @property
    def judged_names(self) -> list[str]:
        """Sorted names of the images any set holds judgments for."""
        return sorted({n for acc in self._sets.values() for n in acc.judgments})

    def add(
        self,
        name: str,
        albedo: Any,
        shade: Any = None,
        *,
        gt_albedo: Any = None,
        gt_shade: Any = None,
        shadow_mask: Any = None,
        valid_mask: Any = None,
    ) -> None:
        """Score the prediction for image ``name``.

        Args:
            name: the image name (judgment key).
            albedo: predicted albedo, (3, H, W) / (H, W, 3) tensor or array in [0, 1],
                any resolution (judgment points resolve at its resolution).
            shade: optional predicted shade, same conventions.
            gt_albedo, gt_shade: optional ground truth (H', W'); the prediction is
                resized to it for the dense metrics.
            shadow_mask: optional (H', W') cast-shadow mask (bool, or > 0.5 / > 127).
            valid_mask: optional (H', W') mask of the pixels the dense metrics count.
        """
        a = as_hwc(albedo, f"albedo of {name!r}")
        shadow = None if shadow_mask is None else _mask(shadow_mask, f"shadow mask of {name!r}")
        valid = None if valid_mask is None else _mask(valid_mask, f"valid mask of {name!r}")
        for acc in self._sets.values():
            if name not in acc.judgments or name in acc.seen:
                continue
            j = acc.judgments[name]
            ra, ca, rb, cb = j.pixels(a.shape[0], a.shape[1])
            l1 = gray_at(a, ra, ca, self.encoding)
            l2 = gray_at(a, rb, cb, self.encoding)
            pred = predict_labels(l1, l2, self.delta)
            acc.true.append(j.labels)
            acc.pred.append(pred)
            acc.weight.append(j.weights)
            acc.per_image.append(float(np.sum(j.weights * (pred != j.labels)) / np.sum(j.weights)))
            if shadow is not None:
                acc.straddle.append(dense.shadow_straddle(j, shadow))
                acc.any_shadow = True
            else:
                acc.straddle.append(np.zeros(len(j), dtype=bool))
            acc.seen.add(name)
        if gt_albedo is not None or gt_shade is not None:
            self._add_dense(a, shade, gt_albedo, gt_shade, shadow, valid)

    def _add_dense(self, a, shade, gt_albedo, gt_shade, shadow, valid) -> None:
        self._n_dense += 1
        for kind, pred, gt in (("albedo", a, gt_albedo), ("shade", shade, gt_shade)):
            if pred is None or gt is None:
                continue
            t = linearize(_to_float(as_hwc(gt, f"ground-truth {kind}")), self.gt_encoding)
            p = _to_float(as_hwc(pred, f"predicted {kind}"), np.float32)
            p = linearize(_resize(p, *t.shape[:2]).astype(np.float64), self.encoding)
            if p.shape[-1] != t.shape[-1]:
                p = np.broadcast_to(p.mean(-1, keepdims=True) if p.shape[-1] == 3 else p, t.shape)
            self._dense.setdefault(f"si_mse_{kind}", []).append(dense.si_mse(p, t, valid))
            self._dense.setdefault(f"si_lmse_{kind}", []).append(
                dense.si_lmse(p, t, valid, self.lmse_window)
            )
            self._dense.setdefault(f"dssim_{kind}", []).append(
                dense.dssim(p, t, valid, self.ssim_window)
            )
            if kind == "albedo" and shadow is not None:
                if shadow.shape != t.shape[:2]:
                    raise ValueError(
                        f"shadow mask {shadow.shape} and ground-truth albedo {t.shape[:2]} "
                        "differ in size"
                    )
                num, den = dense.shadow_leakage_terms(
                    np.maximum(dense.gray(p), 1e-10), t, shadow, valid, **self.leakage
                )
                self._leak[0] += num
                self._leak[1] += den

    @property
    def leakage_terms(self) -> tuple[float, float]:
        """``(sum n_m * ratio_m, sum n_m)`` of the shadow leakage pooled so far
        (:func:`liet.eval.dense.shadow_leakage_terms`); ``shadow_leakage`` is their ratio."""
        return self._leak[0], self._leak[1]

    def result(self, strict: bool = False) -> dict[str, Any]:
        """All figures so far (see the module docstring for the keys).

        Args:
            strict: raise ``KeyError`` when some judged image got no prediction.
        """
        out: dict[str, Any] = {}
        for set_name, acc in self._sets.items():
            prefix = f"{set_name}/" if self._prefixed else ""
            missing = sorted(set(acc.judgments) - acc.seen)
            if strict and missing:
                shown = ", ".join(missing[:10]) + (" ..." if len(missing) > 10 else "")
                raise KeyError(
                    f"{len(missing)} image(s) with judgments in "
                    f"{acc.judgments.source or 'the set'} "
                    f"have no prediction: {shown}"
                )
            out.update({prefix + k: v for k, v in self._set_scores(acc).items()})
            out[prefix + "missing"] = len(missing)
            out[prefix + "missing_judgments"] = sum(len(acc.judgments[n]) for n in missing)
            out[prefix + "missing_images"] = missing
        for k, v in self._dense.items():
            vals = [x for x in v if not math.isnan(x)]
            out[k] = float(np.mean(vals)) if vals else float("nan")
        if self._n_dense:
            out["shadow_leakage"] = (
                self._leak[0] / self._leak[1] if self._leak[1] > 0 else float("nan")
            )
            out["n_dense_images"] = self._n_dense
        return out

    def _set_scores(self, acc: _SetAccumulator) -> dict[str, Any]:
        nan = float("nan")
        if not acc.true:
            return {
                "whdr": nan,
                "whdr_per_image": nan,
                "whdr_e": nan,
                "whdr_non_e": nan,
                "precision": nan,
                "recall": nan,
                "f_score": nan,
                "f_score_hm": nan,
                "n_images": 0,
                "n_judgments": 0,
            }
        true, pred, w = (np.concatenate(x) for x in (acc.true, acc.pred, acc.weight))
        wrong = (true != pred).astype(np.float64)

        def pooled(sel: np.ndarray) -> float:
            s = w[sel].sum()
            return float((w[sel] * wrong[sel]).sum() / s) if s > 0 else nan

        every = np.ones(len(true), dtype=bool)
        out: dict[str, Any] = {
            "whdr": pooled(every),
            "whdr_per_image": float(np.mean(acc.per_image)),
            "whdr_e": pooled(true == LABEL_E),
            "whdr_non_e": pooled(true != LABEL_E),
        }
        out.update(classification_scores(confusion_matrix(true, pred, w)))
        unweighted = classification_scores(confusion_matrix(true, pred))
        out.update({f"{k}_unweighted": v for k, v in unweighted.items()})
        if acc.any_shadow:  # images without a shadow mask add no straddling pair
            st = np.concatenate(acc.straddle)
            out["whdr_shadow_edge"] = pooled(st)
            out["n_shadow_edge"] = int(st.sum())
        out["n_images"] = len(acc.seen)
        out["n_judgments"] = len(true)
        return out


def declared_encoding(sets: Iterator[Judgments] | Sequence[Judgments]) -> str:
    """The encoding the judgment sets' dataset declares (all must agree), else ``"linear"``."""
    found = {j.encoding for j in sets if getattr(j, "encoding", None)}
    if len(found) > 1:
        raise ValueError(
            f"the judgment sets declare different encodings {sorted(found)}; pass encoding="
        )
    return found.pop() if found else "linear"


def _check_names(ev: Evaluator, given: set[str], dense: set[str], strict: bool) -> None:
    """Error when no prediction matches a judged image; warning when only some do."""
    judged = ev.judged_names
    if not judged:
        return
    hit = given & set(judged)
    shown_judged = ", ".join(judged[:8]) + (", ..." if len(judged) > 8 else "")
    if not hit and not (given & dense):
        shown_given = ", ".join(sorted(given)[:5]) + (", ..." if len(given) > 5 else "")
        raise KeyError(
            f"none of the {len(given)} albedo name(s) ({shown_given or 'none given'}) has "
            f"judgments: the judged images are {shown_judged} ({len(judged)} in all); "
            "key the albedos by image name (file stem)"
        )
    missing = len(judged) - len(hit)
    if missing and not strict:
        warnings.warn(
            f"{missing} of {len(judged)} judged image(s) have no albedo and are not scored "
            f"(counted in 'missing'; the judged images are {shown_judged})",
            stacklevel=3,
        )


def evaluate(
    albedos: Mapping[str, Any],
    judgments: JudgmentsArg = None,
    encoding: str | None = None,
    *,
    delta: float = 0.10,
    strict: bool = False,
    gt_albedo: Mapping[str, Any] | None = None,
    gt_shade: Mapping[str, Any] | None = None,
    shades: Mapping[str, Any] | None = None,
    shadow_masks: Mapping[str, Any] | None = None,
    valid_masks: Mapping[str, Any] | None = None,
    gt_encoding: str | None = None,
    reference_size: ReferenceSize = "auto",
    **options: Any,
) -> dict[str, Any]:
    """Score predicted albedos against judgments and, optionally, dense ground truth.

    Args:
        albedos: image name -> predicted albedo, (3, H, W) / (H, W, 3) torch tensor or
            numpy array in [0, 1] (uint8 / uint16 codes accepted), any resolution.
        judgments: a judgment set from :func:`liet.eval.load_judgments`, a path, or a
            mapping ``{"all": ..., "balanced": ...}`` (keys then prefixed ``"all/"``...).
        encoding: how the albedo values encode light: ``"linear"`` (as given),
            ``"srgb"`` or ``"gamma"`` (pure 2.2 power); default ``None``: the encoding
            the judgments' dataset folder declares (``"gamma"`` for the embedded synthetic
            data, whose files and models' outputs are gamma-encoded), else ``"linear"``.
        delta: the WHDR ratio margin (0.10).
        strict: raise ``KeyError`` if an image with judgments has no prediction
            (otherwise it is counted in ``missing``, with a warning).
        gt_albedo, gt_shade: optional name -> ground truth (same conventions).
        shades: optional name -> predicted shade (for the shade dense metrics).
        shadow_masks: optional name -> cast-shadow mask, for ``whdr_shadow_edge`` and
            ``shadow_leakage``.
        valid_masks: optional name -> mask of the pixels the dense metrics count.
        gt_encoding: the ground truth's encoding (default ``encoding``).
        reference_size: CSV reference size when ``judgments`` is a path (default "auto").
        **options: passed to :class:`Evaluator` (``leakage_levels``, ``lmse_window``...).

    Returns:
        A flat dict of figures (see :mod:`liet.eval.evaluate`).

    Raises:
        KeyError: no key of ``albedos`` names a judged image (the message lists the
            judged images), or ``strict`` and some judged image has no albedo.

    Example:
        >>> import warnings
        >>> import numpy as np
        >>> from liet.data.judgments import ImageJudgments, Judgments
        >>> j = Judgments([ImageJudgments.from_pixels("a", [[0, 0]], [[0, 1]], [2], [1.0], (1, 2)),
        ...                ImageJudgments.from_pixels("b", [[0, 0]], [[0, 1]], [0], [1.0], (1, 2))])
        >>> with warnings.catch_warnings(record=True) as caught:
        ...     warnings.simplefilter("always")
        ...     r = evaluate({"a": np.ones((1, 2, 3))}, j)   # "b" has no albedo: a warning
        >>> r["whdr"], r["missing"], r["missing_images"], len(caught)
        (1.0, 1, ['b'], 1)
    """
    ev = Evaluator(
        judgments,
        delta=delta,
        encoding=encoding,
        gt_encoding=gt_encoding,
        reference_size=reference_size,
        **options,
    )
    gt_albedo, gt_shade = gt_albedo or {}, gt_shade or {}
    shades, shadow_masks, valid_masks = shades or {}, shadow_masks or {}, valid_masks or {}
    _check_names(ev, set(albedos), set(gt_albedo) | set(gt_shade), strict)
    for name, albedo in albedos.items():
        if not (ev.wants(name) or name in gt_albedo or name in gt_shade):
            continue
        ev.add(
            name,
            albedo,
            shades.get(name),
            gt_albedo=gt_albedo.get(name),
            gt_shade=gt_shade.get(name),
            shadow_mask=shadow_masks.get(name),
            valid_mask=valid_masks.get(name),
        )
    return ev.result(strict=strict)


# ----------------------------------------------------------------------------- dataset folders


def list_split(root: str | os.PathLike, split: str | None = "test") -> list[str]:
    """The image names of ``split`` in a paired dataset folder.

    ``<root>/splits/<split>.txt`` when it exists (read with
    :func:`liet.data.paired.read_split`). Without it, every image in ``<root>/image`` is
    used when ``split`` is ``"test"`` (as every image is ``"train"`` without a
    ``train.txt``: an evaluation-only folder such as NTT-IID's, or a ``liet prepare-kitti``
    import, which writes only ``train.txt``) or ``None``.

    Raises:
        FileNotFoundError: no ``image/`` folder, no images, or another split without its
            file (each naming the folder or file).
    """
    root = Path(root)
    if not (root / "image").is_dir():
        raise FileNotFoundError(f"dataset {root} has no image/ folder")
    split_file = root / "splits" / f"{split}.txt"
    if split is not None and split_file.exists():
        return read_split(split_file)
    if split not in (None, "test"):
        raise FileNotFoundError(f"split file not found: {split_file}")
    names = sorted(list_files(root / "image", IMAGE_EXTENSIONS))
    if not names:
        raise FileNotFoundError(f"no images in {root / 'image'}")
    return names


def find_judgments(
    root: str | os.PathLike, reference_size: ReferenceSize = "auto"
) -> dict[str, Judgments]:
    """``{"all": ..., "balanced": ...}`` from ``<root>/judgments/``.

    ``all.csv`` is the natural set; ``balanced.csv`` (or, NTT-IID's name for it,
    ``extracted.csv``) the class-balanced one (:data:`liet.data.judgments.JUDGMENT_SETS`).
    Only the sets present are loaded (an empty dict when there are none).
    """
    folder = Path(root) / "judgments"
    out = {}
    for key, files in JUDGMENT_SETS.items():
        path = next((folder / f for f in files if (folder / f).is_file()), None)
        if path is not None:
            out[key] = load_judgments(path, reference_size)
    return out


def _find(folder: Path, name: str, extensions: tuple[str, ...]) -> Path | None:
    for ext in extensions:
        p = folder / f"{name}{ext}"
        if p.is_file():
            return p
    return None


def _batches(root: Path, names: list[str], batch_size: int, lidar: bool) -> Iterator[tuple]:
    """Runs of up to ``batch_size`` same-size images: ``(names, image, lidar, mask)``,
    tensors (B, 3, H, W) and (B, 1, H, W) (``None`` unless ``lidar``)."""
    batch: list[tuple[str, np.ndarray, Any, Any]] = []

    def emit() -> tuple:
        img = torch.from_numpy(np.stack([b[1] for b in batch])).permute(0, 3, 1, 2)
        lid = msk = None
        if lidar:
            lid = torch.from_numpy(np.stack([b[2] for b in batch]))[:, None]
            msk = torch.from_numpy(np.stack([b[3] for b in batch]))[:, None]
        return [b[0] for b in batch], img.contiguous(), lid, msk

    for name in names:
        path = _find(root / "image", name, IMAGE_EXTENSIONS)
        if path is None:
            raise FileNotFoundError(f"no image {root / 'image' / name}.png")
        image = read_image(path)
        lid = msk = None
        if lidar:
            lpath = _find(root / "lidar", name, LIDAR_EXTENSIONS)
            if lpath is None:
                raise FileNotFoundError(f"the model needs LiDAR: no {root / 'lidar' / name}.png")
            lid = read_lidar(lpath)
            mpath = root / "mask" / f"{name}.png"
            msk = read_mask(mpath) if mpath.is_file() else lid > 0
            lid = np.where(msk, lid, np.float32(0.0))
            msk = msk.astype(np.float32)
        if batch and (len(batch) >= batch_size or batch[0][1].shape != image.shape):
            yield emit()
            batch = []
        batch.append((name, image, lid, msk))
    if batch:
        yield emit()


def dataset_encoding(root: str | os.PathLike) -> str:
    """How a dataset folder's 8-bit files encode light, as its ``VERSION.json`` declares.

    ``"gamma"`` for the embedded synthetic dataset (pure power 2.2, judgments labelled on
    the linear ground-truth albedo), ``"linear"`` when nothing is declared (the LIET
    paper's convention for NTT-IID: model outputs are scored as given). See
    :func:`liet.data.io.read_dataset_declaration`.
    """
    return read_dataset_declaration(root)["encoding"] or "linear"


@dataclass
class EvalBatch:
    """What :func:`evaluate_model` hands each :class:`Scorer`, one batch at a time.

    Attributes:
        names: the image names, B of them.
        image: (B, 3, H, W) float32 in [0, 1] (stored values), on the evaluation device.
        lidar: (B, 1, H, W) float32 in [0, 1] (0 where no return), or None when neither
            the model nor any scorer needs LiDAR.
        mask: (B, 1, H, W) float32 in {0, 1}, valid LiDAR pixels, or None.
        albedo: (B, 3, H, W) float32 in [0, 1], the model's albedo, on the CPU.
        shade: (B, 3, H, W) float32 in [0, 1], the model's shade, on the CPU.
        ground_truth: per image, ``{"albedo", "shade": (H, W, 3) array or None,
            "shadow": (H, W) bool or None}``.
    """

    names: list[str]
    image: torch.Tensor
    lidar: torch.Tensor | None
    mask: torch.Tensor | None
    albedo: torch.Tensor
    shade: torch.Tensor
    ground_truth: list[dict[str, Any]]


@runtime_checkable
class Scorer(Protocol):
    """Extra figures for :func:`evaluate_model`, computed batch by batch.

    Set ``needs_lidar = True`` on a scorer that reads ``batch.lidar`` (the folder's LiDAR
    maps are then read even for an image-only model). Keys of :meth:`result` join the
    result dict; they must not clash with the evaluator's own keys.

    Example:
        >>> class MeanAlbedo:
        ...     needs_lidar = False
        ...     def __init__(self):
        ...         self.values = []
        ...     def add(self, model, batch):
        ...         self.values += [float(a.mean()) for a in batch.albedo]
        ...     def result(self):
        ...         return {"mean_albedo": sum(self.values) / len(self.values)}
        >>> isinstance(MeanAlbedo(), Scorer)
        True
    """

    def add(self, model: torch.nn.Module, batch: EvalBatch) -> None: ...

    def result(self) -> dict[str, Any]: ...


def _model_name(model: torch.nn.Module) -> str:
    config = getattr(model, "config", None)
    return str(config.get("name")) if isinstance(config, Mapping) and "name" in config else (
        type(model).__name__
    )


def evaluate_model(
    model: torch.nn.Module,
    root: str | os.PathLike,
    split: str | None = "test",
    *,
    batch_size: int = 1,
    device: str | torch.device = "cpu",
    precision: str = "fp32",
    judgments: JudgmentsArg = None,
    encoding: str | None = None,
    delta: float = 0.10,
    reference_size: ReferenceSize = "auto",
    strict: bool = False,
    dense_metrics: bool = True,
    scorers: Sequence[Scorer] = (),
    progress: bool | None = False,
    **options: Any,
) -> dict[str, Any]:
    """Run ``model`` over a paired dataset folder and score it.

    Reads ``<root>/image/<name>.*`` (:func:`liet.data.io.read_image`) for the names of
    ``split`` (see :func:`list_split`) and, when ``model.needs_lidar``,
    ``<root>/lidar/<name>.png`` (16-bit, /65535; ``.npy`` accepted) with the mask
    ``<root>/mask/<name>.png`` != 0 (default lidar > 0); calls
    ``model.decompose(image, lidar, mask)``; scores the albedos with the judgments
    (default: ``<root>/judgments/all.csv`` as the ``"all"`` set and ``balanced.csv`` --
    or NTT-IID's ``extracted.csv`` -- as the ``"balanced"`` set, restricted to the split)
    and, where ``<root>/albedo``, ``<root>/shade`` and ``<root>/shadow`` exist, the dense
    metrics.

    Domains: the model sees the image as stored in the files, and its outputs are read
    in that same domain: ``encoding`` (default: as the folder's ``VERSION.json``
    declares, :func:`dataset_encoding` -- ``"gamma"`` for the embedded synthetic data,
    ``"linear"``, i.e. as given, otherwise, the LIET paper's convention on NTT-IID)
    decodes outputs and ground truth to linear light before every metric.

    Args:
        model: a :class:`~liet.models.base.DecompositionModel` (moved to ``device``).
        root: the dataset folder.
        split: the split name, or ``None`` for every image.
        batch_size: images per ``decompose`` call (runs of same-size images).
        device: where the model runs (:func:`liet.runtime.resolve_device` spec).
        precision: ``"fp32"``, ``"bf16"`` or ``"auto"`` (autocast, :func:`liet.runtime.autocast`).
        judgments: override the folder's judgments (a path, a set, or a mapping of sets).
        encoding: see above.
        delta: the WHDR ratio margin.
        reference_size: the CSV reference size (default ``"auto"``: the folder's declared
            image size, NTT-IID's 500 x 600 for NTT-IID files, else the images' own
            sizes; see :func:`liet.data.judgments.resolve_reference`).
        strict: raise if a judged image of the split has no prediction.
        dense_metrics: read the ground truth when present.
        scorers: extra :class:`Scorer` objects; their figures join the result.
        progress: a tqdm bar on stderr (``None``: only when stderr is a terminal).
        **options: passed to :class:`Evaluator`.

    Returns:
        The figures of :func:`evaluate`, plus ``n_scored_images`` and the scorers' keys.

    Raises:
        FileNotFoundError: no ``image/`` folder, a split file that does not exist, a
            missing judgment file or LiDAR map.
        NothingToScoreError: the folder has no judgments and no ground truth (and no
            ``judgments`` or ``scorers`` were given).
    """
    root = Path(root)
    names = list_split(root, split)
    if judgments is None:
        sets: JudgmentsArg = {
            k: v.restrict(names) for k, v in find_judgments(root, reference_size).items()
        }
    else:
        parsed, prefixed = _as_sets(judgments, reference_size, root)  # they judge root's images
        parsed = {k: v.restrict(names) for k, v in parsed.items()}
        sets = parsed if prefixed else parsed[""]
    if encoding is None:
        encoding = dataset_encoding(root)
    dirs = {k: root / k for k in ("albedo", "shade", "shadow")}
    has = {k: dense_metrics and d.is_dir() for k, d in dirs.items()}
    if judgments is None and not sets and not (has["albedo"] or has["shade"]) and not scorers:
        raise NothingToScoreError(
            f"nothing to score in {root}: no judgments ({root / 'judgments'}/all.csv, "
            "balanced.csv or extracted.csv) and no albedo/ or shade/ ground truth; give "
            "a judgment file"
        )
    ev = Evaluator(sets, delta=delta, encoding=encoding, **options)
    needs_lidar = bool(getattr(model, "needs_lidar", False))
    read_lidar_maps = needs_lidar or any(getattr(s, "needs_lidar", False) for s in scorers)
    dev = resolve_device(device)
    if isinstance(model, torch.nn.Module):
        model.to(dev)
    count = 0
    bar = tqdm(total=len(names), unit="img", desc=f"eval {_model_name(model)}",
               dynamic_ncols=True, disable=(None if progress is None else not progress))
    try:
        for batch_names, image, lidar, mask in _batches(root, names, batch_size, read_lidar_maps):
            image = image.to(dev)
            if lidar is not None:
                lidar, mask = lidar.to(dev), mask.to(dev)
            with autocast(dev, precision):
                if needs_lidar:
                    albedo, shade = model.decompose(image, lidar, mask)
                else:
                    albedo, shade = model.decompose(image)
            albedo = albedo.detach().float().cpu()
            shade = shade.detach().float().cpu()
            truth = []
            for i, name in enumerate(batch_names):
                gt: dict[str, Any] = {}
                for k in ("albedo", "shade"):
                    p = _find(dirs[k], name, IMAGE_EXTENSIONS) if has[k] else None
                    gt[k] = read_image(p) if p is not None else None
                p = dirs["shadow"] / f"{name}.png"
                gt["shadow"] = read_mask(p) if has["shadow"] and p.is_file() else None
                truth.append(gt)
                ev.add(
                    name,
                    albedo[i],
                    shade[i],
                    gt_albedo=gt["albedo"],
                    gt_shade=gt["shade"],
                    shadow_mask=gt["shadow"],
                )
                count += 1
            if scorers:
                batch = EvalBatch(batch_names, image, lidar, mask, albedo, shade, truth)
                for scorer in scorers:
                    scorer.add(model, batch)
            bar.update(len(batch_names))
    finally:
        bar.close()
    out = ev.result(strict=strict)
    out["n_scored_images"] = count
    for scorer in scorers:
        extra = scorer.result()
        clash = sorted(set(extra) & set(out))
        if clash:
            raise ValueError(f"scorer {type(scorer).__name__} returns keys already taken: {clash}")
        out.update(extra)
    return out
