"""Classic baselines: the DCT Poisson solver, Retinex / Color Retinex, registration."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

import liet
from liet.data.judgments import ImageJudgments, Judgments
from liet.eval import evaluate
from liet.models.base import DecompositionModel
from liet.models.baselines import ColorRetinex, Retinex, poisson_solve

NAMES = ("baseline_r", "baseline_s", "retinex", "color_retinex")


def test_poisson_solver_recovers_exact_gradients():
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:37, 0:53] / 10.0
    u = np.sin(yy) * np.cos(xx) + 0.3 * rng.standard_normal((37, 53))
    v = poisson_solve(np.diff(u, axis=0), np.diff(u, axis=1))
    assert np.abs((v - v.mean()) - (u - u.mean())).max() < 1e-8
    assert abs(v.mean()) < 1e-10
    # degenerate sizes
    assert poisson_solve(np.zeros((0, 4)), np.diff(np.arange(4.0))[None]).shape == (1, 4)
    with pytest.raises(ValueError, match="grad_rows"):
        poisson_solve(np.zeros((3, 4)), np.zeros((3, 3)))


def test_poisson_solver_is_least_squares():
    rng = np.random.default_rng(1)
    gr, gc = rng.standard_normal((5, 6)), rng.standard_normal((6, 5))  # not integrable
    v = poisson_solve(gr, gc)

    def energy(u):
        return ((np.diff(u, axis=0) - gr) ** 2).sum() + ((np.diff(u, axis=1) - gc) ** 2).sum()

    e = energy(v)
    for _ in range(20):
        assert energy(v + 1e-3 * rng.standard_normal(v.shape)) > e


def _scene(color: bool = False):
    """Piecewise-constant albedo x smooth shading, (1, 3, 48, 64), with its gray albedo."""
    rng = np.random.default_rng(2)
    levels = np.array([0.15, 0.3, 0.5, 0.8])
    gray = np.repeat(np.repeat(rng.choice(levels, (4, 4)), 12, 0), 16, 1)
    yy, xx = np.mgrid[0:48, 0:64]
    shading = 0.35 + 0.6 * (0.5 + 0.5 * np.sin(xx / 20.0) * np.cos(yy / 25.0))
    albedo = gray[None] * np.ones((3, 1, 1))
    image = albedo * shading[None]
    return torch.from_numpy(image)[None], gray, shading


def _region_judgments(gray: np.ndarray, n: int = 200) -> Judgments:
    """Judgments between pixels of different regions (and equal ones), labelled from gray."""
    rng = np.random.default_rng(3)
    h, w = gray.shape
    pa = np.stack([rng.integers(0, h, n), rng.integers(0, w, n)], 1)
    pb = np.stack([rng.integers(0, h, n), rng.integers(0, w, n)], 1)
    l1, l2 = gray[pa[:, 0], pa[:, 1]], gray[pb[:, 0], pb[:, 1]]
    labels = np.where(l2 / l1 > 1.1, 1, np.where(l1 / l2 > 1.1, 2, 0))
    return Judgments([ImageJudgments.from_pixels("s", pa, pb, labels, np.ones(n), (h, w))])


@pytest.mark.parametrize("name", ["retinex", "color_retinex"])
def test_retinex_recovers_piecewise_constant_albedo(name):
    image, gray, _ = _scene()
    model = liet.create_model(name)
    albedo, shade = model.decompose(image)
    a = albedo[0].mean(0).numpy()
    corr = np.corrcoef(np.log(a).ravel(), np.log(gray).ravel())[0, 1]
    assert corr > 0.99
    assert evaluate({"s": albedo[0]}, _region_judgments(gray))["whdr"] == 0.0
    # and the plain image does worse
    assert evaluate({"s": image[0]}, _region_judgments(gray))["whdr"] > 0.05


def test_thresholds_change_the_result():
    image, gray, _ = _scene()
    a_keep_all, _ = liet.create_model("retinex", threshold=0.0).decompose(image)
    a_keep_none, s_none = liet.create_model("retinex", threshold=1e9).decompose(image)
    a_default, _ = liet.create_model("retinex").decompose(image)
    # T = 0 keeps every gradient: albedo = the image up to scale
    ratio = (a_keep_all / image.clamp_min(1e-6))[0]
    assert torch.allclose(ratio, ratio.mean(), rtol=1e-6)
    # T = inf keeps none: a constant gray albedo, image chromaticity
    assert torch.allclose(a_keep_none, torch.ones_like(a_keep_none))
    assert not torch.allclose(a_default, a_keep_all)
    c1, _ = liet.create_model("color_retinex", threshold=1e9, color_threshold=1e9).decompose(image)
    assert torch.allclose(c1, torch.ones_like(c1))


def test_color_retinex_uses_chromaticity():
    """A chromatic albedo edge with a small gray step vs an achromatic shadow edge."""
    h, w = 32, 48
    albedo = np.zeros((3, h, w))
    albedo[:, :, :24] = np.array([0.6, 0.3, 0.3])[:, None, None]  # reddish, gray 0.4
    albedo[:, :, 24:] = np.array([0.3, 0.6, 0.54])[:, None, None]  # greenish, gray 0.48
    shade = np.ones((h, w))
    shade[16:] = 0.5  # a hard shadow edge across both materials (log step 0.69)
    image = torch.from_numpy(albedo * shade[None])[None]
    col, _ = ColorRetinex(threshold=1.0, color_threshold=0.1).decompose(image)
    gry, _ = Retinex(threshold=0.3).decompose(image)
    g_col, g_gry = col[0].mean(0), gry[0].mean(0)
    # the shadow edge: kept by gray Retinex, removed by Color Retinex
    assert float(g_col[24, 10] / g_col[8, 10]) == pytest.approx(1.0, abs=1e-6)
    assert float(g_gry[24, 10] / g_gry[8, 10]) == pytest.approx(0.5, abs=1e-6)
    # the chromatic edge (gray ratio 1.2): kept by Color Retinex, missed by gray Retinex (T=0.3)
    assert float(g_col[8, 40] / g_col[8, 10]) == pytest.approx(1.2, abs=1e-6)
    assert float(g_gry[8, 40] / g_gry[8, 10]) == pytest.approx(1.0, abs=1e-6)


def test_registration_config_and_rebuild(tmp_path):
    for name in NAMES:
        assert name in liet.list_models()
        model = liet.create_model(name)
        assert isinstance(model, DecompositionModel) and not model.needs_lidar
        assert model.config["name"] == name
        json.dumps(model.config)
        rebuilt = liet.create_model(name, **{k: v for k, v in model.config.items() if k != "name"})
        assert rebuilt.config == model.config
    m = liet.create_model("color_retinex", threshold=0.4, color_threshold=0.02)
    assert m.config["threshold"] == 0.4 and m.config["color_threshold"] == 0.02
    with pytest.raises(TypeError, match="unknown option.*color_threshold"):
        liet.create_model("retinex", color_threshold=0.1)
    with pytest.raises(TypeError, match="valid options: \\(none\\)"):
        liet.create_model("baseline_r", threshold=0.1)
    with pytest.raises(ValueError, match="threshold"):
        liet.create_model("retinex", threshold=-1)
    path = tmp_path / "cr.safetensors"
    liet.save_model(m, path)
    assert liet.load_model(path).config == m.config


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("shape", [(2, 3, 17, 23), (1, 3, 1, 1), (1, 3, 1, 9)])
def test_decompose_shapes_and_range(name, shape):
    model = liet.create_model(name)
    image = torch.rand(shape, dtype=torch.float64)
    albedo, shade = model.decompose(image)
    assert albedo.shape == shade.shape == image.shape
    assert albedo.dtype == shade.dtype == torch.float64
    for t in (albedo, shade):
        assert torch.isfinite(t).all() and t.min() >= 0 and t.max() <= 1
    recon = albedo * shade
    if name.startswith("baseline"):
        assert torch.allclose(recon, image)
    else:  # exact everywhere: the scale is chosen so that no layer needs clipping
        assert torch.allclose(recon, image, rtol=0, atol=1e-12)
    albedo32, _ = model.decompose(image.float())
    assert albedo32.dtype == torch.float32


def test_baseline_definitions():
    image = torch.rand(1, 3, 8, 8)
    a, s = liet.create_model("baseline_r").decompose(image)
    assert torch.equal(a, image) and torch.equal(s, torch.ones_like(image))
    a, s = liet.create_model("baseline_s").decompose(image)
    assert torch.equal(a, torch.ones_like(image)) and torch.equal(s, image)


# ----------------------------------------------------------------------------- real photos
def _photo_like(seed: int = 0, h: int = 96, w: int = 128):
    """A photo-like 8-bit image: textured materials, smooth light, sensor noise, and a cast
    shadow (shade x 0.3, 10-pixel penumbra) across the pavement. Returns (image (H, W, 3)
    in [0, 1] as stored, gamma-encoded; shadow mask (H, W) in [0, 1])."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    albedo = np.empty((h, w, 3))
    albedo[:] = [0.55, 0.52, 0.48]  # pavement
    albedo[:40] = [0.25, 0.45, 0.70]  # a blue facade
    albedo[20:40, 70:100] = [0.15, 0.12, 0.10]  # a dark window
    albedo *= 1 + 0.05 * rng.standard_normal((h, w, 1))  # surface texture
    shade = 0.55 + 0.45 * np.clip(1 - yy / (1.5 * h), 0, 1)  # smooth light fall-off
    shadow = np.clip(0.5 - (xx - 0.6 * yy - 20) / 10, 0, 1) * (yy >= 48)
    shade = shade * (1 - 0.7 * shadow)
    stored = np.clip(albedo * shade[..., None], 0, 1) ** (1 / 2.2)
    stored = stored + rng.normal(0, 1.5 / 255, (h, w, 3))  # sensor noise
    return np.round(np.clip(stored, 0, 1) * 255) / 255, shadow


def _check_photo_layers(image: np.ndarray, albedo: torch.Tensor, shade: torch.Tensor) -> None:
    """Both layers are images (in [0, 1], the shade varying, not solid white), the albedo
    is not the input, and albedo x shade is the input."""
    a, s = albedo[0].numpy(), shade[0].numpy()
    x = image.transpose(2, 0, 1)
    assert a.min() >= 0 and a.max() <= 1 and s.min() >= 0 and s.max() <= 1
    assert np.abs(a * s - x).max() < 1e-9
    p5, p95 = np.percentile(s[0], [5, 95])
    assert p95 - p5 > 0.2, (p5, p95)  # the shade varies
    assert (s[0] >= 0.999).mean() < 0.5  # and is not a white sheet
    assert np.abs(a - x).mean() > 10 / 255  # the albedo is not the input


@pytest.mark.parametrize("name", ["retinex", "color_retinex"])
def test_retinex_on_a_photo_like_image_keeps_the_shadow_in_the_shade(name):
    image, shadow = _photo_like()
    albedo, shade = liet.create_model(name).decompose(torch.from_numpy(image).permute(2, 0, 1)[None])
    _check_photo_layers(image, albedo, shade)
    in_shadow, lit = shadow > 0.99, shadow < 0.01
    lit[:48] = False  # the lit pavement only

    def ratio(x: np.ndarray) -> float:
        return float(np.median(x[in_shadow]) / np.median(x[lit]))

    g = image.mean(-1)
    s, a = shade[0, 0].numpy(), albedo[0].mean(0).numpy()
    assert ratio(s) < 0.8  # the shade holds the cast shadow...
    assert ratio(a) > ratio(g) + 0.1  # ...so the albedo holds less of it than the image


KITTI_DIR = os.environ.get("LIET_KITTI_DIR")


@pytest.mark.skipif(
    not KITTI_DIR,
    reason="optional real-photo check: set LIET_KITTI_DIR to a KITTI object-benchmark folder "
    "(image_2/, velodyne/, calib/)",
)
@pytest.mark.parametrize("name", ["retinex", "color_retinex"])
def test_retinex_on_real_kitti_frames(name):
    from liet.data import read_image

    frames = sorted(Path(KITTI_DIR, "image_2").glob("*.png"))[:2]
    assert frames, f"no image_2/*.png in {KITTI_DIR}"
    model = liet.create_model(name)
    for path in frames:
        image = read_image(path).astype(np.float64)
        albedo, shade = model.decompose(torch.from_numpy(image).permute(2, 0, 1)[None])
        _check_photo_layers(image, albedo, shade)
        if path.name == "000000.png" and image.shape[:2] == (370, 1224):
            # training frame 000000: the same paving in a tree's shadow and in the sun
            sh, lit = (slice(275, 300), slice(165, 235)), (slice(290, 330), slice(330, 420))
            s, g = shade[0, 0].numpy(), image.mean(-1)
            shade_ratio = np.median(s[sh]) / np.median(s[lit])
            image_ratio = np.median(g[sh]) / np.median(g[lit])
            assert image_ratio < 0.25 and shade_ratio < 0.7, (image_ratio, shade_ratio)
