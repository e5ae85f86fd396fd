"""LiDAR radiometry: the range and incidence falloff of a raw return, and its compensation.

A LiDAR pulse that hits an extended Lambertian surface of reflectance ``rho`` (at the
laser wavelength) at range ``R``, with an angle ``theta`` between the beam and the surface
normal, returns the power (the LiDAR range equation for a target that fills the beam)::

    P_r = P_t * eta * A_r * rho * cos(theta) / (pi * R ** 2)

A sensor that reports raw *intensity* reports this power times its gain, saturating at
full scale; one that reports *reflectivity* has divided the range and incidence terms out
with its own calibration. liet writes the raw intensity as (:func:`intensity_falloff`)::

    I = clip(rho * cos(theta) * (R_ref / max(R, R_min)) ** k, 0, 1)

with ``k = 2``, ``R_ref`` the range at which a white Lambertian target (``rho = 1``) at
normal incidence reaches full scale and ``R_min`` a near-range floor; and its inverse, the
compensation of a raw intensity where the range (and optionally the incidence) is known
(:func:`compensate_intensity`, :class:`RangeCompensation`)::

    rho_hat = I * (max(R, R_min) / R_ref) ** k / max(cos(theta), cos_min)

References: Jelalian, A.V., 1992, Laser Radar Systems (Artech House), the range
equation; Hoefle, B., Pfeifer, N., 2007, Correction of laser scanning intensity data:
data and model-driven approaches, ISPRS Journal of Photogrammetry and Remote Sensing 62,
415-433; Kashani, A.G., Olsen, M.J., Parrish, C.E., Wilson, N., 2015, A review of LIDAR
radiometric processing: from ad hoc intensity correction to rigorous radiometric
calibration, Sensors 15, 28099-28128.

Whether a real sensor's output needs the compensation (and with which exponent) depends
on the sensor: some apply part of it internally. :func:`fit_range_exponent` estimates
``k`` from a scan (about 2 for a raw return, about 0 for calibrated reflectivity); pass it
as ``exponent``. The synthetic data's ``intensity`` mode follows :func:`intensity_falloff`
exactly (docs/data.md, "LiDAR sensor modes").

Every function takes numpy arrays or torch tensors (of any matching or broadcastable
shapes, e.g. (H, W) maps or (1, H, W) items) and returns the same kind.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

__all__ = [
    "MIN_RANGE_M",
    "REFERENCE_RANGE_M",
    "RangeCompensation",
    "compensate_intensity",
    "fit_range_exponent",
    "intensity_falloff",
    "range_from_depth",
]

#: Range (metres) at which a white Lambertian target at normal incidence reads full scale.
REFERENCE_RANGE_M = 10.0
#: Near-range floor (metres) of the falloff: closer returns are treated as at this range.
MIN_RANGE_M = 1.0

Array = Any  # np.ndarray or torch.Tensor


def _is_torch(x: Array) -> bool:
    return isinstance(x, torch.Tensor)


def _maximum(x: Array, floor: float) -> Array:
    return x.clamp(min=floor) if _is_torch(x) else np.maximum(x, floor)


def _clip01(x: Array) -> Array:
    return x.clamp(0.0, 1.0) if _is_torch(x) else np.clip(x, 0.0, 1.0)


def _gain(
    range_m: Array,
    cos_incidence: Array | None,
    ref_range: float,
    exponent: float,
    min_range: float,
    min_cos: float,
) -> Array:
    """``max(cos, min_cos) * (ref_range / max(R, min_range)) ** exponent``."""
    if ref_range <= 0 or min_range <= 0:
        raise ValueError(
            f"ref_range and min_range must be > 0, got ref_range={ref_range}, min_range={min_range}"
        )
    gain = (ref_range / _maximum(range_m, min_range)) ** exponent
    if cos_incidence is not None:
        gain = gain * _maximum(abs(cos_incidence), min_cos)
    return gain


def intensity_falloff(
    reflectance: Array,
    range_m: Array,
    cos_incidence: Array | None = None,
    *,
    ref_range: float = REFERENCE_RANGE_M,
    exponent: float = 2.0,
    min_range: float = MIN_RANGE_M,
    clip: bool = True,
) -> Array:
    """Raw intensity of a return: ``rho * cos(theta) * (R_ref / max(R, R_min)) ** k``.

    Args:
        reflectance: ``rho`` in [0, 1] (any shape).
        range_m: range in metres, broadcastable to ``reflectance``.
        cos_incidence: ``cos(theta)`` (its absolute value is used), or None for normal
            incidence.
        ref_range, exponent, min_range: ``R_ref``, ``k`` and ``R_min`` of the module docstring.
        clip: saturate to [0, 1] as a sensor's output does.

    Returns:
        the intensity, same kind (numpy / torch) and broadcast shape as the inputs.
    """
    out = reflectance * _gain(range_m, cos_incidence, ref_range, exponent, min_range, 0.0)
    return _clip01(out) if clip else out


def compensate_intensity(
    intensity: Array,
    range_m: Array,
    mask: Array | None = None,
    cos_incidence: Array | None = None,
    *,
    ref_range: float = REFERENCE_RANGE_M,
    exponent: float = 2.0,
    min_range: float = MIN_RANGE_M,
    min_cos: float = 0.1,
    clip: bool = True,
) -> Array:
    """Undo the range (and incidence) falloff of a raw intensity: the reflectance estimate.

    ``rho_hat = I * (max(R, R_min) / R_ref) ** k / max(|cos(theta)|, min_cos)``, 0 where
    ``mask`` is False. It inverts :func:`intensity_falloff` exactly wherever the intensity
    did not saturate and ``|cos(theta)| >= min_cos``. Without ``cos_incidence`` only the
    range is compensated (the incidence falloff stays in the result).

    Args:
        intensity: (..., H, W) raw intensity in [0, 1] (e.g. a LiDAR map, 0 off the points).
        range_m: range in metres (sensor to point, along the beam), same shape; values off
            the points are ignored.
        mask: where a return exists (bool or {0, 1}), same shape; None: everywhere.
        cos_incidence: ``cos(theta)`` per point (e.g. from estimated normals), or None.
        ref_range, exponent, min_range: as in :func:`intensity_falloff` (use
            :func:`fit_range_exponent` for a sensor of unknown behaviour).
        min_cos: floor of ``|cos(theta)|``, so grazing returns are not blown up.
        clip: clip the estimate to [0, 1].

    Returns:
        the compensated map, same kind and shape as ``intensity``.
    """
    if _is_torch(intensity):
        as_kind = lambda x: torch.as_tensor(x, dtype=intensity.dtype, device=intensity.device)  # noqa: E731
        range_m = torch.nan_to_num(as_kind(range_m), nan=min_range, posinf=min_range)
    else:
        intensity = np.asarray(intensity)
        as_kind = lambda x: np.asarray(x, dtype=np.float64)  # noqa: E731
        range_m = np.nan_to_num(as_kind(range_m), nan=min_range, posinf=min_range)
    cos = None if cos_incidence is None else as_kind(cos_incidence)
    out = intensity / _gain(range_m, cos, ref_range, exponent, min_range, min_cos)
    if mask is not None:
        out = out * (as_kind(mask) > 0)
    if not _is_torch(out):
        out = out.astype(intensity.dtype if intensity.dtype.kind == "f" else np.float64)
    return _clip01(out) if clip else out


def range_from_depth(depth: Array, fx: float, fy: float, cx: float, cy: float) -> Array:
    """Range along the ray from a camera-depth map (z in metres, (..., H, W)).

    A point seen at pixel (row v, column u) at depth z lies at range
    ``z * sqrt(1 + ((u + 0.5 - cx) / fx) ** 2 + ((v + 0.5 - cy) / fy) ** 2)`` from the
    camera centre (pixel centres; ``fx, fy, cx, cy`` from the projection matrix, e.g.
    ``P2[0, 0], P2[1, 1], P2[0, 2], P2[1, 2]`` of KITTI). For a LiDAR mounted near the
    camera this is its range to within the mounting offset (about 0.3 m on KITTI).
    """
    h, w = depth.shape[-2:]
    cols = (np.arange(w) + 0.5 - cx) / fx
    rows = (np.arange(h) + 0.5 - cy) / fy
    scale = np.sqrt(1.0 + rows[:, None] ** 2 + cols[None, :] ** 2)
    if _is_torch(depth):
        return depth * torch.as_tensor(scale, dtype=depth.dtype, device=depth.device)
    return depth * scale.astype(np.asarray(depth).dtype, copy=False)


def fit_range_exponent(intensity: Array, range_m: Array, mask: Array | None = None) -> float:
    """Least-squares ``k`` of ``log I = a - k log R`` over the returns (a diagnostic).

    About 2 for a raw return of one material seen at many ranges, about 0 for a calibrated
    reflectivity; mixed materials bias it only where reflectance correlates with range.

    Raises:
        ValueError: fewer than 10 usable returns, or no spread of range.
    """
    i = np.asarray(intensity.detach().cpu() if _is_torch(intensity) else intensity, np.float64)
    r = np.asarray(range_m.detach().cpu() if _is_torch(range_m) else range_m, np.float64)
    keep = (i > 0) & np.isfinite(r) & (r > 0)
    if mask is not None:
        m = np.asarray(mask.detach().cpu() if _is_torch(mask) else mask)
        keep &= m > 0
    if keep.sum() < 10:
        raise ValueError(f"need at least 10 returns with intensity > 0, got {int(keep.sum())}")
    x, y = np.log(r[keep]), np.log(i[keep])
    if np.ptp(x) < math.log(1.5):
        raise ValueError("the returns span less than a factor 1.5 of range; k is not defined")
    slope = np.polyfit(x, y, 1)[0]
    return float(-slope)


class RangeCompensation:
    """Item transform: replace ``item["lidar"]`` by :func:`compensate_intensity` of it.

    Reads ``item[range_key]`` (range in metres, same shape as ``lidar``, e.g. (1, H, W)),
    ``item["mask"]`` if present and ``item[cos_key]`` if present; other entries pass
    through. Use it where a dataset provides the range (the KITTI import writes it on
    request), e.g. ``PairedDataset(root, transform=Compose([RangeCompensation(), ...]))``.

    Args:
        ref_range, exponent, min_range, min_cos, clip: as in :func:`compensate_intensity`.
        range_key, cos_key: item keys of the range and incidence maps.
    """

    def __init__(
        self,
        *,
        ref_range: float = REFERENCE_RANGE_M,
        exponent: float = 2.0,
        min_range: float = MIN_RANGE_M,
        min_cos: float = 0.1,
        clip: bool = True,
        range_key: str = "range",
        cos_key: str = "cos_incidence",
    ) -> None:
        self.kwargs = dict(
            ref_range=ref_range, exponent=exponent, min_range=min_range, min_cos=min_cos, clip=clip
        )
        self.range_key = range_key
        self.cos_key = cos_key

    def __call__(self, item: dict[str, Any]) -> dict[str, Any]:
        if "lidar" not in item or self.range_key not in item:
            missing = "lidar" if "lidar" not in item else self.range_key
            raise KeyError(
                f"RangeCompensation needs item[{missing!r}]; the item has {sorted(item)}"
            )
        out = dict(item)
        out["lidar"] = compensate_intensity(
            item["lidar"],
            item[self.range_key],
            item.get("mask"),
            item.get(self.cos_key),
            **self.kwargs,
        )
        return out

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v}" for k, v in self.kwargs.items())
        return f"RangeCompensation({args})"
