"""WHDR and the 3-class precision / recall / F-score of reflectance judgments.

Follows docs/evaluation.md (sec. 2, 3) exactly. At each point the albedo gray level is
``l = max(1e-10, mean over RGB of the linear albedo)``; a judgment is predicted

    '1' (point A / 1 darker) if l2 / l1 > 1 + delta,
    '2' (point B / 2 darker) if l1 / l2 > 1 + delta,
    'E'                      otherwise,

and ``WHDR = sum_i w_i [J_i != J^_i] / sum_i w_i`` (default ``delta = 0.10``).
Labels use the codes of :mod:`liet.data.judgments`: 0 = E, 1 = A, 2 = B.

Example:
    >>> import numpy as np
    >>> from liet.data.judgments import ImageJudgments
    >>> albedo = np.zeros((2, 2, 3)); albedo[0] = 0.2; albedo[1] = 0.8
    >>> j = ImageJudgments.from_pixels("x", [[0, 0], [0, 0]], [[1, 0], [0, 1]],
    ...                                [1, 0], [1.0, 3.0], reference_size=(2, 2))
    >>> whdr(albedo, j)
    0.0
    >>> whdr(np.ones((2, 2, 3)), j)  # a constant albedo calls every pair E
    0.25
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import torch

from liet.data.judgments import LABEL_A, LABEL_B, LABEL_E, ImageJudgments

__all__ = [
    "Encoding",
    "linearize",
    "as_hwc",
    "gray_at",
    "predict_labels",
    "judge",
    "whdr",
    "confusion_matrix",
    "classification_scores",
]

Encoding = Literal["linear", "srgb", "gamma"]
_ENCODINGS = ("linear", "srgb", "gamma")
GAMMA = 2.2


def linearize(x: np.ndarray, encoding: str = "linear") -> np.ndarray:
    """Decode values in [0, 1] to linear light.

    Args:
        x: array of any shape, values in [0, 1].
        encoding: ``"linear"`` (returned as is), ``"srgb"`` (the sRGB transfer curve:
            ``x / 12.92`` for ``x <= 0.04045``, else ``((x + 0.055) / 1.055) ** 2.4``) or
            ``"gamma"`` (a pure power ``x ** 2.2``, the synthetic dataset's encoding).
    """
    if encoding == "linear":
        return x
    if encoding == "srgb":
        x = np.clip(x, 0.0, None)
        return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)
    if encoding == "gamma":
        return np.clip(x, 0.0, None) ** GAMMA
    raise ValueError(f"unknown encoding {encoding!r}; expected one of {_ENCODINGS}")


def as_hwc(x: Any, name: str = "albedo") -> np.ndarray:
    """View an image as an (H, W, C) numpy array (no copy where possible).

    Args:
        x: a torch tensor or numpy array of shape (3, H, W), (H, W, 3), (1, 3, H, W),
            (H, W) or with one channel; float values in [0, 1] or uint8 / uint16 codes.
            A shape that fits both layouts, e.g. (3, 4, 3), is read as (C, H, W) for
            tensors and (H, W, C) for arrays.
        name: used in error messages.
    """
    if isinstance(x, torch.Tensor):
        t = x.detach()
        if t.ndim == 4 and t.shape[0] == 1:
            t = t[0]
        if t.ndim == 3 and t.shape[0] in (1, 3):
            t = t.permute(1, 2, 0)
        if t.dtype in (torch.float16, torch.bfloat16):
            t = t.float()
        a = t.cpu().numpy()
    else:
        a = np.asarray(x)
        if a.ndim == 4 and a.shape[0] == 1:
            a = a[0]
        if a.ndim == 3 and a.shape[-1] not in (1, 3) and a.shape[0] in (1, 3):
            a = np.moveaxis(a, 0, -1)
    if a.ndim == 2:
        a = a[..., None]
    if a.ndim != 3 or a.shape[-1] not in (1, 3):
        raise ValueError(
            f"{name} must have shape (3, H, W), (H, W, 3) or (H, W), got {tuple(np.shape(x))}"
        )
    if a.dtype == np.bool_ or not (
        np.issubdtype(a.dtype, np.floating) or a.dtype in (np.uint8, np.uint16)
    ):
        raise TypeError(f"{name} must be float in [0, 1] or uint8 / uint16, got dtype {a.dtype}")
    return a


def _to_float(a: np.ndarray, dtype: type = np.float64) -> np.ndarray:
    if a.dtype == np.uint8:
        return a.astype(dtype) / 255.0
    if a.dtype == np.uint16:
        return a.astype(dtype) / 65535.0
    return a.astype(dtype, copy=False)


def gray_at(
    albedo: np.ndarray, rows: np.ndarray, cols: np.ndarray, encoding: str = "linear"
) -> np.ndarray:
    """``max(1e-10, mean over channels of the linear albedo)`` at the given pixels.

    Args:
        albedo: (H, W, C) array (see :func:`as_hwc`).
        rows, cols: (N,) integer pixel indices.
        encoding: the albedo's encoding (see :func:`linearize`).

    Returns:
        (N,) float64 gray levels.
    """
    v = linearize(_to_float(albedo[rows, cols]), encoding)
    return np.maximum(1e-10, v.mean(axis=-1))


def predict_labels(l1: np.ndarray, l2: np.ndarray, delta: float = 0.10) -> np.ndarray:
    """The predicted judgments for gray levels ``l1`` (point A / 1) and ``l2`` (B / 2).

    Returns:
        (N,) int8: 1 where ``l2 / l1 > 1 + delta``, 2 where ``l1 / l2 > 1 + delta``, else 0 (E).
    """
    pred = np.full(np.shape(l1), LABEL_E, dtype=np.int8)
    pred[l2 / l1 > 1.0 + delta] = LABEL_A
    pred[l1 / l2 > 1.0 + delta] = LABEL_B
    return pred


def judge(
    albedo: Any, judgments: ImageJudgments, delta: float = 0.10, encoding: str = "linear"
) -> np.ndarray:
    """The predicted label of every judgment of one image.

    Args:
        albedo: the predicted albedo, any resolution (see :func:`as_hwc`).
        judgments: that image's judgments; points resolve at the albedo's resolution.
        delta: the ratio margin of an 'E' prediction.
        encoding: the albedo's encoding.

    Returns:
        (N,) int8 label codes, aligned with ``judgments.labels``.
    """
    a = as_hwc(albedo)
    ra, ca, rb, cb = judgments.pixels(a.shape[0], a.shape[1])
    return predict_labels(gray_at(a, ra, ca, encoding), gray_at(a, rb, cb, encoding), delta)


def whdr(
    albedo: Any, judgments: ImageJudgments, delta: float = 0.10, encoding: str = "linear"
) -> float:
    """WHDR of one image's albedo (NaN when the image has no judgment).

    Args:
        albedo: (3, H, W) / (H, W, 3) in [0, 1], any resolution.
        judgments: the image's judgments.
        delta: the ratio margin (0.10).
        encoding: ``"linear"``, ``"srgb"`` or ``"gamma"``.
    """
    w = judgments.weights
    if not len(w):
        return float("nan")
    wrong = judge(albedo, judgments, delta, encoding) != judgments.labels
    return float(np.sum(w * wrong) / np.sum(w))


def confusion_matrix(
    true: np.ndarray, pred: np.ndarray, weights: np.ndarray | None = None
) -> np.ndarray:
    """The 3 x 3 confusion matrix ``C[true, predicted]``, indexed by label code.

    Codes: 0 = E, 1 = A, 2 = B.

    Args:
        true, pred: (N,) label codes.
        weights: (N,) per-judgment counts; ``None`` counts each judgment as 1.
    """
    w = np.ones(len(true)) if weights is None else np.asarray(weights, dtype=np.float64)
    c = np.zeros((3, 3), dtype=np.float64)
    np.add.at(c, (np.asarray(true, dtype=np.int64), np.asarray(pred, dtype=np.int64)), w)
    return c


def _div(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    out = np.zeros(np.broadcast(a, b).shape)
    np.divide(a, b, out=out, where=b != 0)
    return out


def classification_scores(c: np.ndarray) -> dict[str, float]:
    """Macro precision, recall and F-score of a 3-class confusion matrix (0/0 = 0).

    Per class k: ``P_k = C[k, k] / sum_j C[j, k]``, ``R_k = C[k, k] / sum_j C[k, j]``,
    ``F_k = 2 P_k R_k / (P_k + R_k)``.

    Returns:
        ``precision`` and ``recall`` (means over the three classes), ``f_score`` (mean
        of F_k, the default) and ``f_score_hm`` (harmonic mean of macro P and macro R).
    """
    tp = np.diag(c)
    p = _div(tp, c.sum(axis=0))
    r = _div(tp, c.sum(axis=1))
    f = _div(2 * p * r, p + r)
    mp, mr = float(p.mean()), float(r.mean())
    return {
        "precision": mp,
        "recall": mr,
        "f_score": float(f.mean()),
        "f_score_hm": float(_div(2 * mp * mr, mp + mr)),
    }
