"""Dense metrics: si-MSE, si-LMSE, DSSIM, shadow leakage, shadow-edge WHDR."""

from __future__ import annotations

import numpy as np
import pytest

from liet.data.judgments import ImageJudgments, Judgments
from liet.eval import dssim, evaluate, shadow_leakage, si_lmse, si_mse


@pytest.fixture
def rng():
    return np.random.default_rng(0)


def test_si_mse_scale_invariance(rng):
    t = rng.random((16, 20, 3))
    assert si_mse(t, t) == pytest.approx(0.0, abs=1e-15)
    assert si_mse(0.25 * t, t) == pytest.approx(0.0, abs=1e-15)
    p = rng.random((16, 20, 3))
    assert si_mse(3.0 * p, t) == pytest.approx(si_mse(p, t), rel=1e-12)
    # the closed form: alpha = sum(t p) / sum(p^2)
    alpha = (t * p).sum() / (p * p).sum()
    assert si_mse(p, t) == pytest.approx(((t - alpha * p) ** 2).mean(), rel=1e-12)
    # valid mask: errors outside it do not count
    valid = np.zeros((16, 20), bool)
    valid[:8] = True
    q = t.copy()
    q[8:] = 0.0
    assert si_mse(q * 2, t, valid) == pytest.approx(0.0, abs=1e-15)
    assert si_mse(q * 2, t) > 0


def test_si_lmse_one_scale_per_window(rng):
    t = rng.random((40, 40, 3))
    p = t.copy()
    p[:, 20:] *= 3.0  # a different scale on each half
    assert si_mse(p, t) > 1e-3
    # windows of 10 % of 40 = 4 px (shift 2): only those straddling column 20 see two scales
    assert si_lmse(p, t, window=0.1) < si_mse(p, t)
    assert si_lmse(2 * t, t) == pytest.approx(0.0, abs=1e-14)
    # brute force on a small case
    h = w = 20
    tt, pp = rng.random((h, w, 1)), rng.random((h, w, 1))
    k, s = 2, 1  # 10 % of 20
    errs = [
        si_mse(pp[i : i + k, j : j + k], tt[i : i + k, j : j + k])
        for i in range(0, h - k + 1, s)
        for j in range(0, w - k + 1, s)
    ]
    assert si_lmse(pp, tt) == pytest.approx(np.mean(errs), rel=1e-9)


def test_dssim(rng):
    t = rng.random((24, 24, 3))
    assert dssim(0.5 * t, t) == pytest.approx(0.0, abs=1e-5)
    assert 0.0 < dssim(rng.random((24, 24, 3)), t) <= 1.0
    assert dssim(t[:5, :5], t[:5, :5]) == pytest.approx(0.0, abs=1e-5)  # tiny image


def _scene():
    """Two materials (left 0.6 gray, right reddish), a cast shadow band darkening by 0.3."""
    h, w = 40, 60
    gt = np.zeros((h, w, 3))
    gt[:, :30] = 0.6
    gt[:, 30:] = (0.8, 0.3, 0.2)
    shadow = np.zeros((h, w), bool)
    shadow[10:30, 10:50] = True
    shade = np.where(shadow, 0.3, 1.0)[..., None] * np.ones(3)
    return gt, shade, gt * shade, shadow


def test_shadow_leakage_gt_is_one_and_image_is_darkness():
    gt, _, image, shadow = _scene()
    assert shadow_leakage(gt.mean(-1), gt, shadow, min_pixels=20) == pytest.approx(1.0)
    assert shadow_leakage(image.mean(-1), gt, shadow, min_pixels=20) == pytest.approx(0.3)
    # half the shadow left in the albedo
    half = gt * np.where(shadow, 0.65, 1.0)[..., None]
    assert shadow_leakage(half.mean(-1), gt, shadow, min_pixels=20) == pytest.approx(0.65)
    # materials lacking pixels on one side do not count
    assert np.isnan(shadow_leakage(image.mean(-1), gt, shadow, min_pixels=10_000))


def test_evaluate_dense_keys_and_shadow_edge_whdr():
    gt, shade, image, shadow = _scene()
    # equal-albedo pairs across the shadow edge (E), and a material pair (gray 0.6 vs 0.433)
    ja = ImageJudgments.from_pixels(
        "s",
        [[20, 20], [20, 40], [2, 5]],
        [[2, 20], [38, 40], [2, 55]],
        [0, 0, 2],
        [1.0, 1.0, 1.0],
        reference_size=(40, 60),
    )
    j = Judgments([ja])
    kw = dict(gt_albedo={"s": gt}, gt_shade={"s": shade}, shadow_masks={"s": shadow})
    r_gt = evaluate({"s": gt}, j, shades={"s": shade}, **kw)
    r_img = evaluate({"s": image}, j, shades={"s": np.ones_like(image)}, **kw)
    assert r_gt["whdr"] == 0.0 and r_gt["whdr_shadow_edge"] == 0.0 and r_gt["n_shadow_edge"] == 2
    assert r_img["whdr_shadow_edge"] == 1.0 and r_img["whdr"] == pytest.approx(2 / 3)
    assert r_gt["si_mse_albedo"] == pytest.approx(0.0, abs=1e-12)
    assert r_gt["si_lmse_albedo"] == pytest.approx(0.0, abs=1e-12)
    assert r_gt["dssim_albedo"] == pytest.approx(0.0, abs=1e-5)
    assert r_gt["si_mse_shade"] == pytest.approx(0.0, abs=1e-12)
    assert r_img["si_mse_albedo"] > 0 and r_img["si_mse_shade"] > 0
    assert r_gt["shadow_leakage"] == pytest.approx(1.0)
    assert r_img["shadow_leakage"] == pytest.approx(0.3)
    assert r_gt["n_dense_images"] == 1
    # a half-resolution prediction is resized to the ground truth
    r_small = evaluate({"s": gt[::2, ::2]}, j, **kw)
    assert r_small["si_mse_albedo"] == pytest.approx(0.0, abs=1e-3)
    assert r_small["whdr"] == 0.0


def test_dssim_matches_kornia(rng):
    import kornia
    import torch

    t = rng.random((30, 41, 3))
    p = np.clip(t + 0.2 * rng.standard_normal(t.shape), 0, 1)
    alpha = (t * p).sum() / (p * p).sum()
    ref = kornia.losses.ssim_loss(
        torch.from_numpy(alpha * p).permute(2, 0, 1)[None],
        torch.from_numpy(t).permute(2, 0, 1)[None],
        11,
    )
    assert dssim(p, t) == pytest.approx(float(ref), abs=1e-9)


@pytest.mark.parametrize(
    "convert",
    [
        lambda m: m,
        lambda m: m.astype(np.uint8) * 255,
        lambda m: m.astype(np.float32),
        lambda m: __import__("torch").from_numpy(m)[None],
    ],
)
def test_shadow_mask_forms(convert):
    gt, _, image, shadow = _scene()
    r = evaluate(
        {"s": image},
        None,
        gt_albedo={"s": gt},
        shadow_masks={"s": convert(shadow)},
        leakage_min_pixels=20,
    )
    assert r["shadow_leakage"] == pytest.approx(0.3)
