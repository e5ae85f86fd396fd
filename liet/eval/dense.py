"""Dense metrics against ground truth: si-MSE, si-LMSE, DSSIM, shadow leakage.

All functions take (H, W, C) float arrays (see :func:`liet.eval.whdr.as_hwc`) in the
same domain as the ground truth, and an optional (H, W) boolean ``valid`` mask.

- si-MSE: one scale ``alpha = sum(t p) / sum(p^2)`` per image, the MSE of
  ``t - alpha p`` over the valid pixels (and channels).
- si-LMSE (MPI-Sintel convention): the mean si-MSE over square windows of 10 % of the
  larger side, shifted by half a window, one scale per window.
- DSSIM: ``(1 - SSIM) / 2`` of the scale-matched prediction ``alpha p`` (the value of
  ``kornia.losses.ssim_loss``: 11-tap Gaussian window, sigma 1.5, reflect padding,
  ``max_val = 1``; computed with OpenCV, checked against kornia in the tests), averaged
  over the valid pixels.
- Shadow leakage (liet's own measure): for pixels of the same material, the ratio of
  the median predicted albedo gray inside cast shadow to outside; 1.0 = no shadow left
  in the albedo, the input image scores the shadow's darkness. "Same material" = the
  same ground-truth albedo quantised to ``levels`` bins per channel; a material counts
  when it has ``min_pixels`` pixels on both sides (after eroding the shadow mask and its
  complement by ``margin`` pixels, away from penumbrae), and the per-material ratios are
  averaged weighted by their in-shadow pixel count.

Example:
    >>> import numpy as np
    >>> t = np.random.default_rng(0).random((8, 8, 3))
    >>> round(si_mse(0.5 * t, t), 12)
    0.0
"""

from __future__ import annotations

import cv2
import numpy as np

from liet.data.judgments import ImageJudgments

__all__ = [
    "si_mse",
    "si_lmse",
    "dssim",
    "ssim_map",
    "gray",
    "shadow_leakage",
    "shadow_leakage_terms",
    "shadow_straddle",
]


def _valid(valid: np.ndarray | None, shape: tuple[int, ...]) -> np.ndarray:
    if valid is None:
        return np.ones(shape[:2], dtype=bool)
    v = np.asarray(valid).astype(bool).reshape(shape[:2])
    return v


def _check_pair(pred: np.ndarray, target: np.ndarray) -> None:
    if pred.shape != target.shape or pred.ndim != 3:
        raise ValueError(
            f"prediction {pred.shape} and target {target.shape} must both be (H, W, C) of one shape"
        )


def si_mse(pred: np.ndarray, target: np.ndarray, valid: np.ndarray | None = None) -> float:
    """Scale-invariant MSE with one scale per image.

    Args:
        pred, target: (H, W, C) float arrays.
        valid: optional (H, W) bool mask of the pixels that count.

    Returns:
        ``min_alpha mean_valid (t - alpha p)^2`` (NaN when no pixel is valid).
    """
    _check_pair(pred, target)
    m = _valid(valid, pred.shape)[..., None]
    p, t = np.where(m, pred, 0.0).astype(np.float64), np.where(m, target, 0.0).astype(np.float64)
    n = m.sum() * pred.shape[-1]
    if n == 0:
        return float("nan")
    spp, stp = float((p * p).sum()), float((t * p).sum())
    alpha = stp / spp if spp > 0 else 0.0
    return float(((t - alpha * p) ** 2).sum() / n)


def _box_sums(x: np.ndarray, kh: int, kw: int, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Sums of ``x`` (H, W) over the windows with top-left corners ``rows`` x ``cols``."""
    s = np.zeros((x.shape[0] + 1, x.shape[1] + 1))
    s[1:, 1:] = x.cumsum(0).cumsum(1)
    r0, c0 = rows[:, None], cols[None, :]
    return s[r0 + kh, c0 + kw] - s[r0, c0 + kw] - s[r0 + kh, c0] + s[r0, c0]


def si_lmse(
    pred: np.ndarray,
    target: np.ndarray,
    valid: np.ndarray | None = None,
    window: float = 0.10,
) -> float:
    """Local scale-invariant MSE (MPI-Sintel convention).

    Windows are ``k = max(1, int(window * max(H, W)))`` pixels square (clamped to the image),
    placed every ``max(1, k // 2)`` pixels from the top-left corner while they fit;
    each window gets its own scale, and the result is the mean of the window si-MSEs
    over the windows holding at least one valid pixel.

    Args:
        pred, target: (H, W, C) float arrays.
        valid: optional (H, W) bool mask.
        window: the window side as a fraction of the larger image side.
    """
    _check_pair(pred, target)
    h, w, c = pred.shape
    m = _valid(valid, pred.shape).astype(np.float64)
    p = pred.astype(np.float64) * m[..., None]
    t = target.astype(np.float64) * m[..., None]
    k = max(1, int(window * max(h, w)))
    kh, kw = min(k, h), min(k, w)
    shift = max(1, k // 2)
    rows, cols = np.arange(0, h - kh + 1, shift), np.arange(0, w - kw + 1, shift)
    spp = _box_sums((p * p).sum(-1), kh, kw, rows, cols)
    stp = _box_sums((t * p).sum(-1), kh, kw, rows, cols)
    stt = _box_sums((t * t).sum(-1), kh, kw, rows, cols)
    n = _box_sums(m, kh, kw, rows, cols) * c
    # min over alpha of sum (t - alpha p)^2 = stt - stp^2 / spp
    err = stt - np.divide(stp * stp, spp, out=np.zeros_like(spp), where=spp > 0)
    ok = n > 0.5
    if not ok.any():
        return float("nan")
    return float(np.mean(np.maximum(err[ok], 0.0) / n[ok]))


def _gaussian_1d(window_size: int, sigma: float = 1.5) -> np.ndarray:
    x = np.arange(window_size, dtype=np.float64) - window_size // 2
    if window_size % 2 == 0:
        x += 0.5
    k = np.exp(-(x**2) / (2.0 * sigma**2))
    return k / k.sum()


def ssim_map(
    a: np.ndarray, b: np.ndarray, window_size: int = 11, max_val: float = 1.0, eps: float = 1e-12
) -> np.ndarray:
    """Per-pixel SSIM of two (H, W, C) arrays, with the conventions of ``kornia.metrics.ssim``.

    A sampled Gaussian window (sigma 1.5, ``window_size`` taps), reflect padding ("same"
    size), ``c1 = (0.01 max_val)^2``, ``c2 = (0.03 max_val)^2``, ``eps`` added to the
    denominator; computed in float64 with OpenCV (fast on the CPU for one image).

    Returns:
        (H, W, C) float64 SSIM values.
    """
    k = _gaussian_1d(window_size)

    def blur(x: np.ndarray) -> np.ndarray:
        out = cv2.sepFilter2D(x, cv2.CV_64F, k, k, borderType=cv2.BORDER_REFLECT_101)
        return out.reshape(x.shape)

    a, b = np.ascontiguousarray(a, np.float64), np.ascontiguousarray(b, np.float64)
    c1, c2 = (0.01 * max_val) ** 2, (0.03 * max_val) ** 2
    mu1, mu2 = blur(a), blur(b)
    s1 = blur(a * a) - mu1 * mu1
    s2 = blur(b * b) - mu2 * mu2
    s12 = blur(a * b) - mu1 * mu2
    num = (2 * mu1 * mu2 + c1) * (2 * s12 + c2)
    den = (mu1 * mu1 + mu2 * mu2 + c1) * (s1 + s2 + c2)
    return num / (den + eps)


def dssim(
    pred: np.ndarray,
    target: np.ndarray,
    valid: np.ndarray | None = None,
    window_size: int = 11,
) -> float:
    """``(1 - SSIM) / 2`` of the scale-matched prediction, averaged over valid pixels.

    The per-pixel value is that of ``kornia.losses.ssim_loss`` (clamped to [0, 1]; see
    :func:`ssim_map`), averaged over channels and then over the valid pixels.

    Args:
        pred, target: (H, W, C) float arrays (target in [0, 1]).
        valid: optional (H, W) bool mask.
        window_size: the Gaussian SSIM window.
    """
    _check_pair(pred, target)
    m = _valid(valid, pred.shape)
    if not m.any():
        return float("nan")
    p, t = pred.astype(np.float64), target.astype(np.float64)
    spp = float((p[m] ** 2).sum())
    alpha = float((t[m] * p[m]).sum()) / spp if spp > 0 else 0.0
    d = np.clip((1.0 - ssim_map(alpha * p, t, window_size)) / 2.0, 0.0, 1.0).mean(-1)
    return float(d[m].mean())


def gray(albedo: np.ndarray) -> np.ndarray:
    """(H, W) mean over channels of an (H, W, C) array, float64."""
    return albedo.astype(np.float64).mean(-1)


def _erode(mask: np.ndarray, margin: int) -> np.ndarray:
    if margin <= 0:
        return mask
    k = np.ones((2 * margin + 1, 2 * margin + 1), np.uint8)
    return cv2.erode(mask.astype(np.uint8), k, borderType=cv2.BORDER_REPLICATE).astype(bool)


def shadow_leakage_terms(
    pred_gray: np.ndarray,
    gt_albedo: np.ndarray,
    shadow: np.ndarray,
    valid: np.ndarray | None = None,
    levels: int = 16,
    min_pixels: int = 50,
    margin: int = 2,
) -> tuple[float, float]:
    """The weighted sum of per-material shadow ratios and the sum of weights of one image.

    Args:
        pred_gray: (H, W) predicted albedo gray level (linear or as stored, > 0).
        gt_albedo: (H, W, C) ground-truth albedo in [0, 1] (defines the materials).
        shadow: (H, W) bool, True inside cast shadow.
        valid: optional (H, W) bool mask.
        levels: quantisation bins per channel of the ground-truth albedo.
        min_pixels: least pixels a material needs on each side of the shadow.
        margin: pixels eroded from the shadow mask and from its complement.

    Returns:
        ``(sum_m n_m * ratio_m, sum_m n_m)``, ``n_m`` = in-shadow pixels of material m,
        ``ratio_m = median(gray inside) / median(gray outside)``; ``(0, 0)`` if no material counts.
    """
    h, w = pred_gray.shape
    if gt_albedo.shape[:2] != (h, w) or shadow.shape != (h, w):
        raise ValueError(
            f"shadow leakage: prediction {pred_gray.shape}, ground truth {gt_albedo.shape[:2]} "
            f"and shadow mask {shadow.shape} must share one size"
        )
    v = _valid(valid, (h, w))
    inside = _erode(shadow, margin) & v
    outside = _erode(~shadow, margin) & v
    q = np.clip(np.floor(gt_albedo.astype(np.float64) * levels), 0, levels - 1).astype(np.int64)
    ids = np.zeros((h, w), dtype=np.int64)
    for ch in range(q.shape[-1]):
        ids = ids * levels + q[..., ch]
    num, den = 0.0, 0.0
    ids_in, ids_out = ids[inside], ids[outside]
    g_in, g_out = pred_gray[inside], pred_gray[outside]
    cnt_in = np.bincount(ids_in, minlength=levels ** q.shape[-1])
    cnt_out = np.bincount(ids_out, minlength=levels ** q.shape[-1])
    for mat in np.flatnonzero((cnt_in >= min_pixels) & (cnt_out >= min_pixels)):
        med_in = float(np.median(g_in[ids_in == mat]))
        med_out = max(float(np.median(g_out[ids_out == mat])), 1e-10)
        n = float(cnt_in[mat])
        num += n * med_in / med_out
        den += n
    return num, den


def shadow_leakage(
    pred_gray: np.ndarray,
    gt_albedo: np.ndarray,
    shadow: np.ndarray,
    valid: np.ndarray | None = None,
    levels: int = 16,
    min_pixels: int = 50,
    margin: int = 2,
) -> float:
    """Shadow leakage of one image (see :func:`shadow_leakage_terms`); NaN when no material counts.

    Example:
        >>> import numpy as np
        >>> gt = np.full((20, 20, 3), 0.5); shadow = np.zeros((20, 20), bool); shadow[:, :10] = True
        >>> image_gray = np.where(shadow, 0.1, 0.4)
        >>> shadow_leakage(image_gray, gt, shadow, min_pixels=10)
        0.25
        >>> shadow_leakage(gt.mean(-1), gt, shadow, min_pixels=10)
        1.0
    """
    num, den = shadow_leakage_terms(pred_gray, gt_albedo, shadow, valid, levels, min_pixels, margin)
    return num / den if den > 0 else float("nan")


def shadow_straddle(judgments: ImageJudgments, shadow: np.ndarray) -> np.ndarray:
    """(N,) bool: the judgments with one point in cast shadow and the other lit.

    Args:
        judgments: one image's judgments (resolved at the shadow mask's resolution).
        shadow: (H, W) bool cast-shadow mask.
    """
    ra, ca, rb, cb = judgments.pixels(shadow.shape[0], shadow.shape[1])
    return shadow[ra, ca] != shadow[rb, cb]
