"""The simulated LiDAR: its scan pattern and what it reports in each sensor mode.

The scanner sits at the camera centre, level, with scan lines at fixed elevations: each
(beam, azimuth) sample is projected into the image; the pixel it lands on is a return
unless it sees the sky, lies beyond ``max_range``, the beam or the sample dropped out, or
the sample hit glass and passed through (40 % of glass hits). Which pixels return is the
same in every mode, and so is every random draw: a seed gives the same scan, and the
same image and judgments, whatever the mode. No mode sees the sun's shade or its cast
shadows (a LiDAR is its own, active light source).

What a return reports (``rho`` = the material's 905 nm reflectance of
:mod:`liet.data.synthetic.nir` times ``1 + 0.12 n`` with ``n`` a world-anchored texture in
[-1, 1], clipped to 1; ``z1, z2`` independent standard normal draws per return):

- ``"ideal"``: the gray linear visible albedo ``mean_c(albedo)`` of the pixel, the gray
  level WHDR judges; no noise. A control, not a sensor: it tells what a LiDAR that saw the
  visible albedo would give.
- ``"reflectivity"``: a calibrated reflectivity, range and incidence removed as sensors
  that report reflectivity do: ``clip(rho (1 + s_m z1) + s_r z2, 1/65535, 1)``.
- ``"intensity"`` (the default): the raw return of :func:`liet.data.lidar.intensity_falloff`
  with its noise, saturating like a sensor's output:
  ``clip(rho |cos theta| (R_ref / max(R, R_min))^2 (1 + s_m z1) + s_i z2, 1/65535, 1)``,
  ``R`` the range and ``theta`` the incidence angle at the pixel.

With ``s_m = 0.05`` (speckle and gain jitter), ``s_r = 0.005`` (calibration residual, about
one step of an 8-bit reflectivity output), ``s_i = 4 / 65535`` (a few counts of detector
noise on the 16-bit output), ``R_ref = 10 m``, ``R_min = 1 m``. The values are stored as
16-bit PNGs (value / 65535), so every return reads at least one count (> 0) and the mask
is written alongside.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from liet.data.lidar import MIN_RANGE_M, REFERENCE_RANGE_M, intensity_falloff
from liet.data.synthetic.nir import WAVELENGTH_NM
from liet.data.synthetic.scene import KIND_ID, Scene

__all__ = [
    "DEFAULT_LIDAR_MODE",
    "LIDAR_MODES",
    "LidarConfig",
    "SceneSurfaces",
    "check_lidar_mode",
    "scan",
]

#: The sensor modes, in order of realism.
LIDAR_MODES: tuple[str, ...] = ("ideal", "reflectivity", "intensity")
#: The default mode (what recipes get unless they ask for another).
DEFAULT_LIDAR_MODE = "intensity"
_FLOOR = 1.0 / 65535.0  # one count of the 16-bit output


def check_lidar_mode(mode: str) -> str:
    """``mode`` if it is one of :data:`LIDAR_MODES`.

    Raises:
        ValueError: naming the valid modes.
    """
    if mode not in LIDAR_MODES:
        raise ValueError(f"unknown LiDAR mode {mode!r}; valid modes: {', '.join(LIDAR_MODES)}")
    return mode


@dataclass(frozen=True)
class LidarConfig:
    """Scan pattern and sensor model of the simulated LiDAR.

    Attributes:
        mode: what a return reports, one of :data:`LIDAR_MODES` (module docstring).
        beams: number of scan lines (elevation rows) before dropping; fewer on small
            images, so that lines stay at least ``min_beam_spacing_px`` apart.
        elevation: (lowest, highest) beam elevation in degrees above the horizontal.
        drop_beams: probability that a whole beam is missing (a gap).
        azimuth_step_px: horizontal sample spacing, in image pixels at the image centre.
        dropout: probability that one sample gives no return.
        max_range: no return beyond this distance (metres).
        min_beam_spacing_px: smallest spacing of the scan lines in image rows.
        reference_range, min_range: ``R_ref`` and ``R_min`` of the intensity falloff (m).
        gain_noise: ``s_m``, relative noise of reflectivity and intensity (1 sigma).
        reflectivity_noise: ``s_r``, additive noise of the reflectivity (1 sigma).
        intensity_noise: ``s_i``, additive noise of the intensity (1 sigma).
    """

    mode: str = DEFAULT_LIDAR_MODE
    beams: int = 40
    elevation: tuple[float, float] = (-24.0, 2.5)
    drop_beams: float = 0.1
    azimuth_step_px: float = 1.6
    dropout: float = 0.08
    max_range: float = 80.0
    min_beam_spacing_px: float = 2.0
    reference_range: float = REFERENCE_RANGE_M
    min_range: float = MIN_RANGE_M
    gain_noise: float = 0.05
    reflectivity_noise: float = 0.005
    intensity_noise: float = 4.0 / 65535.0

    def __post_init__(self) -> None:
        check_lidar_mode(self.mode)

    def describe(self) -> dict[str, Any]:
        """The model as plain data (written to the dataset's version stamp)."""
        out = asdict(self)
        out["elevation"] = list(self.elevation)
        out["wavelength_nm"] = WAVELENGTH_NM
        return out


@dataclass(frozen=True)
class SceneSurfaces:
    """The per-pixel maps of a render that the LiDAR reads, all (H, W).

    Attributes:
        surface: bool, not sky.
        depth: float32 range from the camera centre (metres; inf for the sky).
        material: int material index.
        cos_incidence: float32 ``|n . d|`` of the pixel's ray and surface normal.
        gray_albedo: float32 mean linear visible albedo.
        nir_texture: float32 texture in [-1, 1] anchored to the surface.
    """

    surface: np.ndarray
    depth: np.ndarray
    material: np.ndarray
    cos_incidence: np.ndarray
    gray_albedo: np.ndarray
    nir_texture: np.ndarray


def _scan_pattern(
    scene: Scene,
    rng: np.random.Generator,
    cfg: LidarConfig,
    maps: SceneSurfaces,
    kinds: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices (K,) of the pixels that return, drawn from ``rng``."""
    cam = scene.camera
    H, W = cam.height, cam.width
    lo_e, hi_e = cfg.elevation
    span_px = math.radians(hi_e - lo_e) * cam.focal
    n_beams = int(max(4, min(cfg.beams, span_px / cfg.min_beam_spacing_px)))
    beams = np.linspace(lo_e, hi_e, n_beams) + rng.normal(0.0, 0.08, n_beams)
    beams = beams[rng.random(n_beams) >= cfg.drop_beams]
    half_fov = math.atan(cam.width / 2 / cam.focal) + 0.05
    step = cfg.azimuth_step_px / cam.focal
    az = np.arange(-half_fov, half_fov, step)
    el = np.radians(beams)[:, None] + rng.normal(0.0, 2e-4, (beams.size, az.size))
    azj = az[None, :] + rng.uniform(-0.3, 0.3, (beams.size, az.size)) * step + cam.yaw
    d = np.stack(
        [np.cos(el) * np.sin(azj), np.sin(el) * np.ones_like(azj), np.cos(el) * np.cos(azj)], -1
    )
    d = d.reshape(-1, 3)
    zc = d @ cam.forward
    keep = zc > 1e-3
    d, zc = d[keep], zc[keep]
    u = cam.cx + cam.focal * (d @ cam.right) / zc
    v = cam.cy - cam.focal * (d @ cam.up) / zc
    j, i = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    inside = (i >= 0) & (i < H) & (j >= 0) & (j < W)
    i, j = i[inside], j[inside]
    flat = np.unique(i * W + j)
    flat = flat[rng.random(flat.size) >= cfg.dropout]
    i, j = flat // W, flat % W
    ok = maps.surface[i, j] & (maps.depth[i, j] <= cfg.max_range)
    m = maps.material[i, j]
    glass = kinds[m] == KIND_ID["glass"]
    ok &= ~(glass & (rng.random(m.size) < 0.4))  # glass often gives no return
    return i[ok], j[ok]


def scan(
    scene: Scene,
    rng: np.random.Generator,
    cfg: LidarConfig,
    maps: SceneSurfaces,
    mtab: dict[str, np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """Simulate the scan; returns (values (H, W) float32 in [0, 1], mask (H, W) bool).

    ``mtab`` is :meth:`Materials.arrays` of the scene. The random draws do not depend on
    ``cfg.mode`` (module docstring).
    """
    H, W = scene.camera.height, scene.camera.width
    i, j = _scan_pattern(scene, rng, cfg, maps, mtab["kind"])
    z1 = rng.standard_normal(i.size)
    z2 = rng.standard_normal(i.size)
    if cfg.mode == "ideal":
        value = maps.gray_albedo[i, j].astype(np.float64)
    else:
        rho = np.minimum(
            mtab["nir"][maps.material[i, j]] * (1.0 + 0.12 * maps.nir_texture[i, j]), 1.0
        )
        if cfg.mode == "reflectivity":
            value = rho * (1.0 + cfg.gain_noise * z1) + cfg.reflectivity_noise * z2
        else:
            raw = intensity_falloff(
                rho.astype(np.float64),
                maps.depth[i, j].astype(np.float64),
                maps.cos_incidence[i, j].astype(np.float64),
                ref_range=cfg.reference_range,
                min_range=cfg.min_range,
                clip=False,
            )
            value = raw * (1.0 + cfg.gain_noise * z1) + cfg.intensity_noise * z2
        value = np.clip(value, _FLOOR, 1.0)
    out = np.zeros((H, W), np.float32)
    mask = np.zeros((H, W), bool)
    out[i, j] = value
    mask[i, j] = True
    return out, mask
