"""WHDR and precision / recall / F on hand-built judgment sets with known answers."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from liet.data.judgments import ImageJudgments, Judgments, load_judgments
from liet.eval import classification_scores, confusion_matrix, evaluate, linearize, whdr

from ._helpers import derived_rows, random_rows, write_ntt_csv


def _pair_set(l1: float, l2: float, label: int, name: str = "p") -> tuple[np.ndarray, Judgments]:
    """A 1 x 2 gray albedo (l1, l2) and one judgment between its two pixels."""
    albedo = np.array([[l1, l2]], dtype=np.float64)  # (H, W) = (1, 2), one channel
    j = ImageJudgments.from_pixels(name, [[0, 0]], [[0, 1]], [label], [1.0], reference_size=(1, 2))
    return albedo, Judgments([j])


def test_delta_boundary_is_strict():
    assert 0.55 / 0.5 == 1 + 0.1  # exactly on the boundary in float64
    albedo, j = _pair_set(0.5, 0.55, 0)
    assert evaluate({"p": albedo}, j)["whdr"] == 0.0  # ratio == 1 + delta -> E
    albedo, j = _pair_set(0.5, 0.5501, 1)
    assert evaluate({"p": albedo}, j)["whdr"] == 0.0  # above -> point 1 darker
    albedo, j = _pair_set(0.5, 0.75, 0)
    assert evaluate({"p": albedo}, j, delta=0.5)["whdr"] == 0.0
    assert evaluate({"p": albedo}, j, delta=0.49)["whdr"] == 1.0


@pytest.mark.parametrize("l1, l2, label", [(0.2, 0.8, 1), (0.8, 0.2, 2), (0.5, 0.52, 0)])
def test_a_b_e_mapping(l1, l2, label):
    albedo, j = _pair_set(l1, l2, label)
    assert whdr(albedo, j["p"]) == 0.0
    for other in {0, 1, 2} - {label}:
        albedo, j = _pair_set(l1, l2, other)
        assert whdr(albedo, j["p"]) == 1.0


def test_gray_is_mean_of_linear_rgb_and_floor():
    # gray of (0.9, 0, 0) = 0.3 vs (0.1, 0.1, 0.1) = 0.1 -> point B darker
    albedo = np.array([[[0.9, 0.0, 0.0], [0.1, 0.1, 0.1]]])
    j = Judgments([ImageJudgments.from_pixels("p", [[0, 0]], [[0, 1]], [2], [1.0], (1, 2))])
    assert evaluate({"p": albedo}, j)["whdr"] == 0.0
    # zero albedo at both points: floor 1e-10 on both -> E
    j0 = Judgments([ImageJudgments.from_pixels("p", [[0, 0]], [[0, 1]], [0], [1.0], (1, 2))])
    assert evaluate({"p": np.zeros((1, 2, 3))}, j0)["whdr"] == 0.0


def test_encoding_linearises_before_scoring():
    # stored 0.5 vs 0.53: ratio 1.06 (E) as given; linear ratio 1.06 ** 2.2 > 1.1 (point 1 darker)
    albedo, j = _pair_set(0.5, 0.53, 1)
    assert evaluate({"p": albedo}, j)["whdr"] == 1.0
    assert evaluate({"p": albedo}, j, encoding="gamma")["whdr"] == 0.0
    assert evaluate({"p": albedo}, j, encoding="srgb")["whdr"] == 0.0
    x = np.array([0.0, 0.04045, 0.5, 1.0])
    np.testing.assert_allclose(
        linearize(x, "srgb"), [0, 0.04045 / 12.92, 0.21404114, 1.0], atol=1e-8
    )
    with pytest.raises(ValueError, match="unknown encoding"):
        evaluate({"p": albedo}, j, encoding="log")


def test_confusion_matrix_and_scores_hand_computed():
    # codes: 0 = E, 1 = A, 2 = B
    true = np.array([1, 1, 2, 0, 0, 0])
    pred = np.array([1, 0, 2, 0, 1, 2])
    c = confusion_matrix(true, pred)
    np.testing.assert_array_equal(c, [[1, 1, 1], [1, 1, 0], [0, 0, 1]])
    s = classification_scores(c)
    assert s["precision"] == pytest.approx(0.5)
    assert s["recall"] == pytest.approx((1 / 3 + 1 / 2 + 1) / 3)
    assert s["f_score"] == pytest.approx((0.4 + 0.5 + 2 / 3) / 3)
    assert s["f_score_hm"] == pytest.approx(0.55)
    # weighted counts, and 0/0 = 0 for a class never predicted nor present
    cw = confusion_matrix(np.array([0, 0, 1]), np.array([0, 1, 1]), np.array([2.0, 1.0, 1.0]))
    np.testing.assert_array_equal(cw, [[2, 1, 0], [0, 1, 0], [0, 0, 0]])
    sw = classification_scores(cw)
    assert sw["precision"] == pytest.approx((1 + 0.5 + 0) / 3)
    assert sw["recall"] == pytest.approx((2 / 3 + 1 + 0) / 3)


def test_constant_albedo_closed_forms_on_ntt_csv(tmp_path):
    rng = np.random.default_rng(3)
    names = [f"{i:02d}_20210114092721{i:02d}" for i in range(4)]  # NTT-IID image names
    rows = random_rows(rng, names, 400)
    path = write_ntt_csv(tmp_path / "all.csv", rows)
    j = load_judgments(path)  # NTT-IID's own names: its 500 x 600 reference size
    assert j.reference == "NTT-IID's image size 500 x 600"
    w = np.array([float(r[6]) for r in rows])
    lab = np.array([r[5] for r in rows])
    keep = w > 0
    share_non_e = w[keep & (lab != "E")].sum() / w[keep].sum()
    share_e = 1 - share_non_e
    albedos = {n: torch.full((3, 500, 600), 0.4) for n in names}
    r = evaluate(albedos, j)
    assert r["whdr"] == pytest.approx(share_non_e, abs=1e-12)
    assert r["recall"] == pytest.approx(1 / 3, abs=1e-15)
    assert r["recall_unweighted"] == pytest.approx(1 / 3, abs=1e-15)
    assert r["precision"] == pytest.approx(share_e / 3, abs=1e-12)
    f_e = 2 * share_e / (1 + share_e)
    assert r["f_score"] == pytest.approx(f_e / 3, abs=1e-12)
    assert r["whdr_e"] == 0.0 and r["whdr_non_e"] == 1.0
    assert r["n_judgments"] == int(keep.sum()) and r["missing"] == 0
    per_image = []
    for n in names:
        sel = keep & np.array([row[0] == n for row in rows])
        per_image.append(w[sel & (lab != "E")].sum() / w[sel].sum())
    assert r["whdr_per_image"] == pytest.approx(np.mean(per_image), abs=1e-12)
    # the same at another resolution, and as (H, W, 3) numpy arrays
    r2 = evaluate({n: np.full((50, 60, 3), 0.9) for n in names}, j)
    assert r2["whdr"] == r["whdr"]


def test_ground_truth_albedo_scores_zero_and_resolution_independence(tmp_path):
    rng = np.random.default_rng(0)
    gt = np.repeat(np.repeat(rng.uniform(0.05, 1.0, (5, 6)), 8, axis=0), 10, axis=1)  # 40 x 60
    rows = derived_rows(gt, "scene", rng, 300)
    j = load_judgments(write_ntt_csv(tmp_path / "all.csv", rows), reference_size=(40, 60))
    assert evaluate({"scene": gt}, j)["whdr"] == 0.0
    big = np.kron(gt, np.ones((3, 3)))  # 120 x 180, nearest upsampling
    r = evaluate({"scene": np.stack([big] * 3)}, j)  # (3, H, W) numpy
    assert r["whdr"] == 0.0 and r["f_score"] == 1.0 and r["precision"] == 1.0
    # scale-invariant, not offset-invariant
    assert evaluate({"scene": 0.3 * gt}, j)["whdr"] == 0.0
    assert evaluate({"scene": gt + 0.5}, j)["whdr"] > 0.0


def test_pooled_vs_per_image_and_e_split():
    # image a: 1 judgment weight 3 right; image b: 1 judgment weight 1 wrong
    a_alb, _ = _pair_set(0.2, 0.8, 1)
    ja = ImageJudgments.from_pixels("a", [[0, 0]], [[0, 1]], [1], [3.0], (1, 2))
    jb = ImageJudgments.from_pixels("b", [[0, 0]], [[0, 1]], [0], [1.0], (1, 2))
    r = evaluate({"a": a_alb, "b": a_alb}, Judgments([ja, jb]))
    assert r["whdr"] == pytest.approx(0.25)
    assert r["whdr_per_image"] == pytest.approx(0.5)
    assert r["whdr_e"] == 1.0 and r["whdr_non_e"] == 0.0
    assert r["n_images"] == 2


def test_missing_predictions_are_reported_or_raise():
    alb, j = _pair_set(0.2, 0.8, 1, name="a")
    jb = ImageJudgments.from_pixels("b", [[0, 0]], [[0, 1]], [0], [1.0, 2.0][:1], (1, 2))
    js = Judgments([j["a"], jb])
    with pytest.warns(UserWarning, match=r"1 of 2 judged image\(s\) have no albedo.*a, b"):
        r = evaluate({"a": alb, "unjudged": alb}, js)
    assert r["missing"] == 1 and r["missing_images"] == ["b"] and r["missing_judgments"] == 1
    assert r["n_images"] == 1
    with pytest.raises(KeyError, match="1 image"):
        evaluate({"a": alb}, js, strict=True)


def test_several_sets_are_prefixed(tmp_path):
    alb, j = _pair_set(0.2, 0.8, 1)
    r = evaluate({"p": alb}, {"all": j, "balanced": j})
    assert r["all/whdr"] == 0.0 and r["balanced/whdr"] == 0.0 and "whdr" not in r


def test_names_matching_no_judged_image_are_an_error():
    alb, j = _pair_set(0.2, 0.8, 1, name="img_0007")
    with pytest.raises(KeyError, match=r"none of the 2 albedo name\(s\) \(img01, img02\).*"
                                       r"judged images are img_0007"):
        evaluate({"img01": alb, "img02": alb}, j)
    with pytest.raises(KeyError, match="none given"):
        evaluate({}, j)


def test_albedo_layouts_and_dtypes():
    hwc = np.zeros((4, 5, 3), np.float32)
    hwc[..., :] = np.linspace(0.1, 1.0, 5)[None, :, None]
    j = Judgments([ImageJudgments.from_pixels("p", [[0, 0]], [[3, 4]], [1], [1.0], (4, 5))])
    for alb in (
        hwc,
        hwc.transpose(2, 0, 1),
        torch.from_numpy(hwc).permute(2, 0, 1),
        torch.from_numpy(hwc).permute(2, 0, 1)[None].half(),
        (hwc * 255).round().astype(np.uint8),
        hwc[..., 0],
    ):
        assert evaluate({"p": alb}, j)["whdr"] == 0.0
    with pytest.raises(ValueError, match="shape"):
        evaluate({"p": np.zeros((2, 4, 5))}, j)
