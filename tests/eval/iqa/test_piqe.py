"""PIQE: range, direction on blockiness / noise, determinism, dtype and layout handling."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from liet.eval.iqa import piqe, piqe_maps


def _natural(h: int = 128, w: int = 160, seed: int = 0) -> np.ndarray:
    """A smooth, textured 'natural-ish' RGB image (H, W, 3) in [0, 1]: 1/f^1.25 noise."""
    rng = np.random.default_rng(seed)
    fy, fx = np.fft.fftfreq(h)[:, None], np.fft.rfftfreq(w)[None]
    f = np.hypot(fx, fy)
    f[0, 0] = 1.0

    def field() -> np.ndarray:
        spec = rng.standard_normal((h, w // 2 + 1)) + 1j * rng.standard_normal((h, w // 2 + 1))
        x = np.fft.irfft2(spec / f**1.25, s=(h, w))
        return (x - x.min()) / (x.max() - x.min())

    g = field()
    return np.stack([g, 0.7 * g + 0.3 * field(), g**1.2], axis=-1)


def _blocky(img: np.ndarray, b: int = 8) -> np.ndarray:
    h, w = img.shape[:2]
    means = img.reshape(h // b, b, w // b, b, -1).mean(axis=(1, 3))
    return np.repeat(np.repeat(means, b, axis=0), b, axis=1)


@pytest.fixture(scope="module")
def image() -> np.ndarray:
    return _natural()


def test_smooth_textured_image_scores_well(image):
    s = piqe(image)
    assert 0 <= s < 35  # "excellent" / "good" on MATLAB's scale


def test_blockiness_and_noise_score_worse(image):
    clean = piqe(image)
    rng = np.random.default_rng(1)
    noisy = np.clip(image + rng.normal(0, 0.08, image.shape), 0, 1)
    assert piqe(_blocky(image)) > clean + 30
    assert piqe(noisy) > clean + 20
    maps = piqe_maps(_blocky(image))
    assert maps["artifacts"].mean() > piqe_maps(image)["artifacts"].mean()
    assert piqe_maps(noisy)["noise"].mean() > piqe_maps(image)["noise"].mean()


def test_range_and_flat_image():
    assert piqe(np.full((40, 40, 3), 0.3)) == 100.0  # no active block
    rng = np.random.default_rng(0)
    for _ in range(3):
        s = piqe(rng.random((33, 47)))
        assert 0.0 <= s <= 100.0


def test_deterministic_and_dtype_invariant(image):
    s = piqe(image)
    assert piqe(image) == s
    assert piqe(image.astype(np.float32)) == pytest.approx(s, abs=0.1)  # rounding ties only
    u8 = np.rint(image * 255).astype(np.uint8)  # an 8-bit image scores the same in any dtype
    s8 = piqe(u8)
    on_grid = u8.astype(np.float64) / 255
    t = torch.from_numpy(on_grid).permute(2, 0, 1)  # (3, H, W) tensor
    for variant in (on_grid, on_grid.astype(np.float32), t, t.float(), t.to(torch.bfloat16)):
        if variant.dtype != torch.bfloat16:  # bf16 has no 8-bit grid: close only
            assert piqe(variant) == s8
        else:
            assert piqe(variant) == pytest.approx(s8, abs=5)
    assert s8 == pytest.approx(s, abs=0.5)


def test_gray_and_rgb_handling(image):
    gray = np.rint(image[..., 1] * 255) / 255  # on the 8-bit grid
    s = piqe(gray)
    assert piqe(np.repeat(gray[..., None], 3, axis=-1)) == s  # gray RGB = gray
    assert piqe(np.repeat(gray[None], 3, axis=0)) == s  # (3, H, W)
    assert piqe(gray[None]) == s and piqe(gray[..., None]) == s  # (1, H, W), (H, W, 1)
    assert piqe(torch.from_numpy(gray)) == s
    luma = np.rint(np.rint(image * 255) @ np.array([0.298936, 0.587043, 0.114021])) / 255
    assert piqe(image) == piqe(luma)  # RGB is scored on its BT.601 luma


def test_masks_shape_and_odd_sizes():
    img = _natural(37, 50)
    maps = piqe_maps(img)
    for key in ("activity", "artifacts", "noise"):
        assert maps[key].shape == (37, 50) and maps[key].dtype == bool
    assert not (maps["artifacts"] & ~maps["activity"]).any()


def test_invalid_inputs():
    with pytest.raises(ValueError, match="shape"):
        piqe(np.zeros((2, 8, 8, 3)))
    with pytest.raises(ValueError, match="channels"):
        piqe(np.zeros((8, 8, 4)))
    with pytest.raises(ValueError, match="NaN"):
        piqe(np.full((8, 8), np.nan))
    with pytest.raises(TypeError):
        piqe(np.zeros((8, 8), dtype=np.int64))
