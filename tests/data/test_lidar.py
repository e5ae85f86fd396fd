"""LiDAR radiometry (liet.data.lidar) and the physics of the synthetic sensor modes on a
constructed one-wall scene: reflectivity ignores range, incidence and shadow; intensity
falls off as documented; the compensation transform undoes the falloff."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from liet.data import (
    RangeCompensation,
    compensate_intensity,
    fit_range_exponent,
    intensity_falloff,
    range_from_depth,
)
from liet.data.lidar import MIN_RANGE_M, REFERENCE_RANGE_M
from liet.data.synthetic import LidarConfig, render_scene

from .conftest import wall_scene

QUIET = {"gain_noise": 0.0, "reflectivity_noise": 0.0, "intensity_noise": 0.0}


def _wall_returns(distance, yaw=0.0, *, mode, sun_blocked=False, **cfg):
    scene, wall = wall_scene(distance, yaw, sun_blocked=sun_blocked)
    r = render_scene(scene, np.random.default_rng(0), lidar=LidarConfig(mode=mode, **cfg))
    return r, r.lidar_mask & (r.material == wall), float(scene.materials.nir[wall])


def test_falloff_formula():
    rho = np.array([0.5, 0.5, 0.5, 0.9, 0.2])
    rng = np.array([20.0, 10.0, 0.5, 2.0, 40.0])
    cos = np.array([0.5, 1.0, 1.0, 1.0, -0.25])  # the sign of the cosine does not matter
    out = intensity_falloff(rho, rng, cos)
    expected = [0.5 * 0.5 * 0.25, 0.5, 1.0, 1.0, 0.2 * 0.25 / 16]  # R < R_min -> R_min; clip
    assert out == pytest.approx(expected, rel=1e-12)
    assert intensity_falloff(0.9, 2.0, clip=False) == pytest.approx(0.9 * 25)
    assert REFERENCE_RANGE_M == 10.0 and MIN_RANGE_M == 1.0
    with pytest.raises(ValueError, match="ref_range"):
        intensity_falloff(rho, rng, ref_range=0.0)


@pytest.mark.parametrize("kind", ["numpy", "torch"])
def test_compensation_inverts_the_falloff(kind):
    g = np.random.default_rng(3)
    rho = g.uniform(0.02, 1.0, (1, 24, 32))
    rng = g.uniform(0.3, 80.0, (1, 24, 32))
    cos = g.uniform(-1.0, 1.0, (1, 24, 32))
    mask = g.random((1, 24, 32)) < 0.3
    if kind == "torch":
        rho, rng, cos = (torch.from_numpy(x).float() for x in (rho, rng, cos))
        mask = torch.from_numpy(mask)
    raw = intensity_falloff(rho, rng, cos)  # saturated where the gain is large
    back = compensate_intensity(raw, rng, mask, cos, min_cos=0.1)
    assert type(back) is type(raw) and back.shape == raw.shape
    if kind == "torch":
        assert back.dtype == torch.float32
        rho, raw, back, cos, mask = (np.asarray(x) for x in (rho, raw, back, cos, mask))
    exact = mask & (raw < 1) & (np.abs(cos) >= 0.1)
    assert exact.sum() > 50
    np.testing.assert_allclose(back[exact], rho[exact], rtol=1e-5)
    assert np.all(back[~mask] == 0) and back.max() <= 1
    # range only: the incidence term stays in
    no_cos = compensate_intensity(raw, rng, mask)
    np.testing.assert_allclose(no_cos[exact], (rho * np.abs(cos))[exact], rtol=1e-5)


def test_compensation_ignores_range_off_the_points():
    lidar = np.zeros((4, 5), np.float32)
    lidar[1, 2] = 0.25
    mask = lidar > 0
    depth = np.full((4, 5), np.inf, np.float32)  # e.g. the sky
    depth[1, 2] = 20.0
    depth[0, 0] = np.nan
    out = compensate_intensity(lidar, depth, mask)
    assert out.dtype == np.float32 and np.isfinite(out).all()
    assert out[1, 2] == pytest.approx(1.0) and out.sum() == pytest.approx(1.0)


def test_range_from_depth():
    depth = np.full((3, 4), 10.0)
    fx = fy = 2.0
    out = range_from_depth(depth, fx, fy, cx=2.0, cy=1.5)
    # pixel (row 1, col 2) looks along ((2.5 - 2) / 2, (1.5 - 1.5) / 2, 1)
    assert out[1, 2] == pytest.approx(10.0 * np.sqrt(1 + 0.25**2))
    assert out.min() >= 10.0
    t = range_from_depth(torch.full((1, 3, 4), 10.0), fx, fy, 2.0, 1.5)
    assert isinstance(t, torch.Tensor) and t[0, 1, 2].item() == pytest.approx(out[1, 2], rel=1e-6)


def test_fit_range_exponent():
    g = np.random.default_rng(0)
    rng = g.uniform(5.0, 60.0, 500)
    rho = g.uniform(0.2, 0.4, 500)
    raw = intensity_falloff(rho, rng, ref_range=5.0)  # never saturated
    assert fit_range_exponent(raw, rng) == pytest.approx(2.0, abs=0.15)
    assert fit_range_exponent(rho, rng) == pytest.approx(0.0, abs=0.15)
    with pytest.raises(ValueError, match="at least 10"):
        fit_range_exponent(raw[:5], rng[:5])
    with pytest.raises(ValueError, match="factor 1.5"):
        fit_range_exponent(raw, np.full(500, 7.0))


def test_range_compensation_item_transform():
    rng = torch.full((1, 6, 8), 20.0)
    lidar = torch.zeros(1, 6, 8)
    lidar[0, 2, 3] = 0.1
    item = {"image": torch.rand(3, 6, 8), "lidar": lidar, "mask": lidar > 0, "range": rng}
    out = RangeCompensation()(item)
    assert out["lidar"][0, 2, 3].item() == pytest.approx(0.4) and out[
        "lidar"
    ].sum().item() == pytest.approx(0.4)
    assert out["image"] is item["image"] and item["lidar"][0, 2, 3].item() == pytest.approx(0.1)
    item["cos_incidence"] = torch.full((1, 6, 8), 0.5)
    assert RangeCompensation()(item)["lidar"][0, 2, 3].item() == pytest.approx(0.8)
    assert "ref_range=10.0" in repr(RangeCompensation())
    with pytest.raises(KeyError, match="'range'"):
        RangeCompensation()({"lidar": lidar})


def test_reflectivity_ignores_range_incidence_and_shadow():
    means = []
    for distance, yaw, blocked in (
        (8.0, 0.0, False),
        (16.0, 0.0, False),
        (8.0, 35.0, False),
        (8.0, 0.0, True),
    ):
        r, wall, nir = _wall_returns(distance, yaw, mode="reflectivity", sun_blocked=blocked)
        assert wall.sum() > 300
        if blocked:
            assert r.shadow[wall].all()  # the wall lies in a cast shadow ...
        else:
            assert not r.shadow[wall].any()
        means.append(r.lidar[wall].mean())
    # ... and the reflectivity is the wall's 905 nm reflectance wherever it is seen from
    assert means == pytest.approx([nir] * 4, rel=0.03)
    inten = [_wall_returns(d, mode="intensity")[0] for d in (8.0, 16.0)]
    walls = [_wall_returns(d, mode="intensity")[1] for d in (8.0, 16.0)]
    near, far = (r.lidar[w].mean() for r, w in zip(inten, walls))
    assert far < 0.4 * near  # the raw return is not range-free


def test_intensity_falls_off_as_documented():
    for distance, yaw in ((6.0, 0.0), (14.0, 0.0), (9.0, 40.0)):
        refl, wall, _ = _wall_returns(distance, yaw, mode="reflectivity", **QUIET)
        inten, wall_i, _ = _wall_returns(distance, yaw, mode="intensity", **QUIET)
        assert np.array_equal(wall, wall_i)  # the same returns in both modes
        m = inten.lidar_mask  # the wall and the ground
        expected = intensity_falloff(refl.lidar[m], inten.depth[m], inten.cos_incidence[m])
        expected = np.maximum(expected, 1.0 / 65535)  # every return reads at least one count
        np.testing.assert_allclose(inten.lidar[m], expected, rtol=2e-6, atol=1e-9)
        assert (inten.depth[m] > 0).all() and (inten.cos_incidence[m] <= 1).all()


def test_compensating_a_synthetic_intensity_gives_its_reflectivity():
    refl, wall, _ = _wall_returns(9.0, 25.0, mode="reflectivity")
    inten, _, _ = _wall_returns(9.0, 25.0, mode="intensity")
    comp = compensate_intensity(inten.lidar, inten.depth, inten.lidar_mask, inten.cos_incidence)
    ok = wall & (inten.lidar < 1)
    assert ok.sum() > 300
    diff = np.abs(comp[ok] - refl.lidar[ok])  # the same noise draws, but not the same noise
    assert np.median(diff) < 0.004 and diff.max() < 0.03
    range_only = compensate_intensity(inten.lidar, inten.depth, inten.lidar_mask)
    np.testing.assert_allclose(range_only[ok], (comp * inten.cos_incidence)[ok], rtol=1e-5)
