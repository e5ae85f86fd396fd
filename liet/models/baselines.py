"""Classic baselines of LIET's Table 1: Baseline-R, Baseline-S, Retinex, Color Retinex.

- Baseline-R and Baseline-S (Bell, Bala, Snavely 2014, "Intrinsic Images in the Wild"):
  the albedo is the input image and the shade constant, or the reverse.
- Retinex and Color Retinex as evaluated by Grosse, Johnson, Adelson, Freeman 2009
  ("Ground truth dataset and baseline evaluations for intrinsic image algorithms"):
  the forward differences of the log gray image are kept where they are classified as
  albedo changes (gray: ``|g| > T``; colour: chromatic part of the per-channel log
  gradients ``||g - mean_c g|| > T_color`` or gray part ``|mean_c g| > T_gray``) and the
  log albedo is the least-squares (Poisson) integral of the kept gradients, solved
  exactly on the grid with a DCT (Neumann boundary conditions, :func:`poisson_solve`).

Outputs (all baselines, in the domain of the input, no learned weights):

- Baseline-R: ``albedo = image``, ``shade = 1``; Baseline-S: ``albedo = 1``,
  ``shade = image`` -- so ``image = albedo * shade`` holds exactly.
- Retinex / Color Retinex: gray albedo ``a = exp(u + c)``, coloured with the image
  chromaticity ``albedo_c = a * image_c / gray(image)``, and a gray shade
  ``s = gray(image) / a`` replicated to three channels, so ``albedo * shade = image``
  exactly. WHDR does not depend on the free constant ``c``; it decides whether both
  layers are images in [0, 1]. ``c`` is the value at which the fewest pixels would leave
  [0, 1] (:func:`fit_log_scale`; among equals the brightest albedo, so the brightest
  albedo is 1 whenever that needs no clipping). The pixels that still leave the range
  are fixed without breaking the product: where ``s > 1`` the pixel is fully lit
  (``s = 1``, albedo = image), where the albedo would exceed 1 it is set to 1 and the
  shade takes the rest. (Scaling the albedo's maximum to 1 instead, as before, turns a
  real photo's shade into solid white and its albedo into the input: see
  docs/reference.md, "Baselines on real photos".)

The thresholds are config values (``threshold=``, ``color_threshold=``); their grids
are :data:`RETINEX_GRID` and :data:`COLOR_RETINEX_GRID`, and
:func:`liet.eval.fit_threshold` picks the grid value with the lowest WHDR on a set of
images with judgments.

Example:
    >>> import torch
    >>> from liet.models.baselines import retinex
    >>> model = retinex(threshold=0.1)
    >>> albedo, shade = model.decompose(torch.rand(1, 3, 16, 20))
    >>> albedo.shape, float(albedo.max()) <= 1.0
    (torch.Size([1, 3, 16, 20]), True)
"""

from __future__ import annotations

import inspect
import itertools
from typing import Any

import numpy as np
import scipy.fft
import torch
from torch import Tensor

from liet.models._registry import register_model
from liet.models.base import DecompositionModel

__all__ = [
    "BaselineR",
    "BaselineS",
    "Retinex",
    "ColorRetinex",
    "RETINEX_GRID",
    "COLOR_RETINEX_GRID",
    "fit_log_scale",
    "poisson_solve",
    "baseline_r",
    "baseline_s",
    "retinex",
    "color_retinex",
]

#: Candidate gray-gradient thresholds T of Retinex (log units per pixel).
RETINEX_GRID: tuple[float, ...] = (0.005, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3)
#: Candidate ``(threshold, color_threshold)`` pairs (T_gray, T_color) of Color Retinex.
COLOR_RETINEX_GRID: tuple[tuple[float, float], ...] = tuple(
    itertools.product((0.05, 0.1, 0.2, 0.3, 0.5, 1.0), (0.005, 0.01, 0.02, 0.03, 0.05, 0.1))
)

# Defaults chosen on real photos as well as synthetic scenes (docs/reference.md, "Baselines
# on real photos"). The synthetic benchmark alone favours low thresholds (T = 0.02 and
# (0.05, 0.01) score 0.156 / 0.155 balanced WHDR on the embedded test split, tending to
# Baseline-R), but on real photos -- texture and sensor noise make most log gradients
# exceed them -- they keep 75 % of the gradients of a KITTI frame and put its cast shadow
# into the albedo (shadowed / lit shade 0.98 on the same paving). At T = 0.1 and
# (0.15, 0.1) the shade holds part of the shadow (0.62 / 0.64) and varies (5th-95th
# percentile 0.50-1.00), for 0.190 / 0.200 balanced WHDR on the synthetic split.
_RETINEX_DEFAULT = 0.1
_COLOR_DEFAULT = (0.15, 0.1)
_EPS = 1e-3


def poisson_solve(grad_rows: np.ndarray, grad_cols: np.ndarray) -> np.ndarray:
    """Least-squares integration of a gradient field on a grid (DCT, Neumann boundary).

    Finds ``u`` minimising ``sum (u[i+1, j] - u[i, j] - grad_rows[i, j])^2 +
    sum (u[i, j+1] - u[i, j] - grad_cols[i, j])^2`` exactly: the normal equations are
    the Neumann grid Laplacian, which the type-II DCT diagonalises.

    Args:
        grad_rows: (H - 1, W) forward differences along the rows (down).
        grad_cols: (H, W - 1) forward differences along the columns (right).

    Returns:
        (H, W) float64 solution with zero mean (the solution is unique up to a constant).

    Example:
        >>> import numpy as np
        >>> u = np.random.default_rng(0).random((5, 7))
        >>> v = poisson_solve(np.diff(u, axis=0), np.diff(u, axis=1))
        >>> bool(np.allclose(v, u - u.mean()))
        True
    """
    gr = np.asarray(grad_rows, dtype=np.float64)
    gc = np.asarray(grad_cols, dtype=np.float64)
    h, w = gr.shape[0] + 1, gc.shape[1] + 1
    if gr.shape != (h - 1, w) or gc.shape != (h, w - 1):
        raise ValueError(
            f"grad_rows {gr.shape} and grad_cols {gc.shape} must be (H - 1, W) and (H, W - 1)"
        )
    # right-hand side D^T g (the negative divergence of the field)
    rhs = np.zeros((h, w))
    rhs[:-1, :] -= gr
    rhs[1:, :] += gr
    rhs[:, :-1] -= gc
    rhs[:, 1:] += gc
    lam_r = 2.0 - 2.0 * np.cos(np.pi * np.arange(h) / h)
    lam_c = 2.0 - 2.0 * np.cos(np.pi * np.arange(w) / w)
    denom = lam_r[:, None] + lam_c[None, :]
    denom[0, 0] = 1.0
    coef = scipy.fft.dctn(rhs, type=2, norm="ortho")
    coef /= denom
    coef[0, 0] = 0.0
    return scipy.fft.idctn(coef, type=2, norm="ortho")


def fit_log_scale(log_albedo: np.ndarray, log_gray: np.ndarray,
                  log_max_chroma: np.ndarray) -> float:
    """The constant ``c`` for ``a = exp(log_albedo + c)`` that clips the fewest pixels.

    A pixel's albedo leaves [0, 1] when ``log_albedo + c + log_max_chroma > 0`` and its
    shade ``gray / a`` when ``log_gray - log_albedo - c > 0``. The count of such pixels is
    piecewise constant in ``c``; the largest ``c`` of its minimum is returned (the
    brightest albedo that costs no extra clipping).

    Args:
        log_albedo: (H, W) log gray albedo up to a constant.
        log_gray: (H, W) log gray image.
        log_max_chroma: (H, W) log of the largest channel / gray ratio (0 for gray pixels).

    Example:
        >>> import numpy as np
        >>> g = np.array([[0.2, 0.4]])      # albedo = image up to scale: no pixel need clip
        >>> c = fit_log_scale(np.log(g), np.log(g), np.zeros_like(g))
        >>> np.exp(np.log(g) + c)           # the brightest albedo at 1, shade 0.4 everywhere
        array([[0.5, 1. ]])
    """
    albedo_at = -(log_albedo + log_max_chroma).ravel()  # albedo clips for c > albedo_at
    shade_at = (log_gray - log_albedo).ravel()  # shade clips for c < shade_at
    cand = np.concatenate([albedo_at, shade_at])
    a_sorted, s_sorted = np.sort(albedo_at), np.sort(shade_at)
    clipped = np.searchsorted(a_sorted, cand, side="left") + (
        len(s_sorted) - np.searchsorted(s_sorted, cand, side="right")
    )
    best = clipped.min()
    return float(cand[clipped == best].max())


class _Baseline(DecompositionModel):
    """A parameter-free baseline: ``config`` holds everything needed to rebuild it."""

    def __init__(self, config: dict[str, Any]) -> None:
        super().__init__()
        self.config = config

    def extra_repr(self) -> str:
        return ", ".join(f"{k}={v!r}" for k, v in self.config.items() if k != "name")


class BaselineR(_Baseline):
    """Albedo = input image, shade = 1 (LIET Table 1, "Baseline-R")."""

    def __init__(self) -> None:
        super().__init__({"name": "baseline_r"})

    def _decompose(self, image: Tensor, lidar: Tensor | None, mask: Tensor | None):
        image = image.clamp(0, 1)
        return image.clone(), torch.ones_like(image)


class BaselineS(_Baseline):
    """Albedo = 1 (constant), shade = input image (LIET Table 1, "Baseline-S")."""

    def __init__(self) -> None:
        super().__init__({"name": "baseline_s"})

    def _decompose(self, image: Tensor, lidar: Tensor | None, mask: Tensor | None):
        image = image.clamp(0, 1)
        return torch.ones_like(image), image.clone()


class Retinex(_Baseline):
    """Grayscale Retinex (Grosse et al. 2009): keep log-gray gradients with ``|g| > T``.

    Args:
        threshold: T, in log units per pixel of the input's values (as given: for 8-bit
            gamma-encoded files the log gradients are those of the encoded values).
        eps: floor of the values before the log.
    """

    def __init__(self, threshold: float = _RETINEX_DEFAULT, eps: float = _EPS) -> None:
        super().__init__({"name": "retinex", "threshold": float(threshold), "eps": float(eps)})
        if not threshold >= 0:
            raise ValueError(f"threshold must be >= 0, got {threshold}")
        if not eps > 0:
            raise ValueError(f"eps must be > 0, got {eps}")

    def albedo_gradients(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Boolean masks of the albedo gradients of one image.

        Args:
            image: (3, H, W) float64 in [0, 1].

        Returns:
            ``(rows, cols)`` of shapes (H - 1, W) and (H, W - 1): True = albedo change.
        """
        log_gray = np.log(np.maximum(image.mean(0), self.config["eps"]))
        t = self.config["threshold"]
        return (np.abs(np.diff(log_gray, axis=0)) > t, np.abs(np.diff(log_gray, axis=1)) > t)

    def decompose_array(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Decompose one (3, H, W) float64 image in [0, 1] into (albedo, shade) (3, H, W)."""
        eps = self.config["eps"]
        image = np.clip(image, 0.0, 1.0)
        gray = image.mean(0)
        log_gray = np.log(np.maximum(gray, eps))
        keep_r, keep_c = self.albedo_gradients(image)
        gr = np.where(keep_r, np.diff(log_gray, axis=0), 0.0)
        gc = np.where(keep_c, np.diff(log_gray, axis=1), 0.0)
        u = poisson_solve(gr, gc) if gray.size > 1 else np.zeros_like(gray)
        # image chromaticity, mean over channels = 1 (neutral where the image is black)
        chroma = np.divide(image, gray, out=np.ones_like(image), where=gray > 0)
        max_chroma = chroma.max(0)
        a = np.exp(u + fit_log_scale(u, log_gray, np.log(max_chroma)))
        shade = gray / a
        lit = shade > 1.0  # brighter than full light: the pixel is all albedo
        a = np.where(lit, gray, a)
        over = a * max_chroma > 1.0  # albedo above 1: the shade takes the rest
        a = np.where(over, 1.0 / max_chroma, a)
        shade = np.where(lit, 1.0, np.where(over, gray * max_chroma, shade))
        albedo = np.minimum(a * chroma, 1.0)  # exact up to rounding
        return albedo, np.broadcast_to(np.clip(shade, 0.0, 1.0), image.shape)

    def _decompose(self, image: Tensor, lidar: Tensor | None, mask: Tensor | None):
        x = image.detach().to("cpu", torch.float64).numpy()
        pairs = [self.decompose_array(x[i]) for i in range(x.shape[0])]
        albedo = torch.from_numpy(np.stack([p[0] for p in pairs]))
        shade = torch.from_numpy(np.stack([p[1] for p in pairs]))
        return (
            albedo.to(device=image.device, dtype=image.dtype),
            shade.to(device=image.device, dtype=image.dtype),
        )


class ColorRetinex(Retinex):
    """Color Retinex (Grosse et al. 2009): an albedo gradient changes chromaticity or is large.

    A forward difference with per-channel log gradients ``g`` (3 values) is an albedo
    change if ``||g - mean_c g||_2 > color_threshold`` or ``|mean_c g| > threshold``;
    the kept gradients are those of the log gray image, integrated as in :class:`Retinex`.

    Args:
        threshold: T_gray (log units per pixel).
        color_threshold: T_color.
        eps: floor of the values before the log.
    """

    def __init__(
        self,
        threshold: float = _COLOR_DEFAULT[0],
        color_threshold: float = _COLOR_DEFAULT[1],
        eps: float = _EPS,
    ) -> None:
        super().__init__(threshold, eps)
        if not color_threshold >= 0:
            raise ValueError(f"color_threshold must be >= 0, got {color_threshold}")
        self.config = {
            "name": "color_retinex",
            "threshold": float(threshold),
            "color_threshold": float(color_threshold),
            "eps": float(eps),
        }

    def albedo_gradients(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        log_c = np.log(np.maximum(image, self.config["eps"]))  # (3, H, W)
        out = []
        for axis in (1, 2):
            g = np.diff(log_c, axis=axis)
            g_gray = g.mean(0)
            chromatic = np.sqrt(((g - g_gray) ** 2).sum(0))
            out.append(
                (chromatic > self.config["color_threshold"])
                | (np.abs(g_gray) > self.config["threshold"])
            )
        return out[0], out[1]


def _build(cls: type, name: str, overrides: dict[str, Any]) -> DecompositionModel:
    params = list(inspect.signature(cls.__init__).parameters)[1:]
    allowed = {"name", *params}
    unknown = sorted(set(overrides) - allowed)
    if unknown:
        valid = ", ".join(sorted(allowed - {"name"})) or "(none)"
        raise TypeError(f"{name}: unknown option(s) {unknown}; valid options: {valid}")
    if overrides.get("name", name) != name:
        raise ValueError(f"{name}: config name {overrides['name']!r} does not match")
    return cls(**{k: v for k, v in overrides.items() if k != "name"})


@register_model
def baseline_r(**overrides: Any) -> DecompositionModel:
    """Baseline-R: albedo = image, shade = 1."""
    return _build(BaselineR, "baseline_r", overrides)


@register_model
def baseline_s(**overrides: Any) -> DecompositionModel:
    """Baseline-S: albedo = 1, shade = image."""
    return _build(BaselineS, "baseline_s", overrides)


@register_model
def retinex(**overrides: Any) -> DecompositionModel:
    """Grayscale Retinex (Grosse et al. 2009); overrides ``threshold``, ``eps``."""
    return _build(Retinex, "retinex", overrides)


@register_model
def color_retinex(**overrides: Any) -> DecompositionModel:
    """Color Retinex (Grosse et al. 2009); overrides ``threshold``, ``color_threshold``, ``eps``."""
    return _build(ColorRetinex, "color_retinex", overrides)
