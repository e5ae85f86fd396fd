import math

import pytest
import torch
from torch.autograd import gradcheck

from liet.losses import SmoothnessLoss
from liet.losses.functional import smoothness_loss, smoothness_weights


def srgb_to_linear(x: float) -> float:
    return x / 12.92 if x <= 0.04045 else ((x + 0.055) / 1.055) ** 2.4


def features(rgb: tuple[float, float, float], eps: float = 1e-6) -> tuple[float, float, float]:
    lin = [srgb_to_linear(c) for c in rgb]
    s = sum(lin)
    return lin[0] / (s + eps), lin[1] / (s + eps), s / 3


def affinity(p: tuple[float, float, float], q: tuple[float, float, float]) -> float:
    (r1, g1, i1), (r2, g2, i2) = features(p), features(q)
    chroma = ((r1 - r2) ** 2 + (g1 - g2) ** 2) / 0.025**2
    return math.exp(-chroma) * math.exp(-((i1 - i2) ** 2) / 0.1**2)


def naive_single_scale(albedo: torch.Tensor, image: torch.Tensor) -> float:
    """sum over the 8 offsets of the mean over in-bounds pairs, / (8 C); loops only."""
    _, c, h, w = albedo.shape
    total = 0.0
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy == dx == 0:
                continue
            values = []
            for y in range(h):
                for x in range(w):
                    yn, xn = y + dy, x + dx
                    if not (0 <= yn < h and 0 <= xn < w):
                        continue
                    p = tuple(image[0, :, y, x].tolist())
                    q = tuple(image[0, :, yn, xn].tolist())
                    wgt = affinity(p, q)
                    for ch in range(c):
                        values.append(wgt * abs(albedo[0, ch, y, x] - albedo[0, ch, yn, xn]).item())
            total += sum(values) / len(values)
    return total / (8 * c)


def test_weights_by_hand():
    a, b = (0.5, 0.5, 0.5), (0.51, 0.5, 0.5)
    image = torch.tensor([a, b]).T.reshape(1, 3, 1, 2)
    weights = smoothness_weights(image)
    offsets = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dy, dx) != (0, 0)]
    by_offset = dict(zip(offsets, weights))
    expected = affinity(a, b)
    assert 0.5 < expected < 0.95  # a case where the weight matters
    assert by_offset[(0, 1)].shape == (1, 1, 1, 1)
    assert by_offset[(0, 1)].item() == pytest.approx(expected, rel=1e-5)
    assert by_offset[(0, -1)].item() == pytest.approx(expected, rel=1e-5)
    assert by_offset[(1, 0)].numel() == 0  # no vertical pair in a 1-row image


def test_loss_by_hand_on_a_tiny_case():
    a, b = (0.5, 0.5, 0.5), (0.51, 0.5, 0.5)
    image = torch.tensor([a, b]).T.reshape(1, 3, 1, 2)
    albedo = torch.tensor([[[[0.2, 0.6]]]])
    # only the offsets (0, -1) and (0, 1) have pairs, each mean = w * 0.4; / (8 * 1)
    expected = 2 * affinity(a, b) * 0.4 / 8
    value = smoothness_loss(albedo, image, scale_weights=(1.0,))
    assert value.item() == pytest.approx(expected, rel=1e-5)


def test_uniform_image_counts_each_in_bounds_pair():
    albedo = torch.tensor([[[[0.0, 1.0], [0.0, 1.0]]]]).expand(1, 3, 2, 2)
    image = torch.full((1, 3, 2, 2), 0.5)
    # 6 of the 8 offsets have a mean difference 1, (+-1, 0) have 0; / (8 * 3)
    assert smoothness_loss(albedo, image, scale_weights=(1.0,)).item() == pytest.approx(0.25)


def test_matches_a_naive_loop_with_in_bounds_borders():
    image = torch.rand(1, 3, 3, 4) * 0.05 + 0.5  # close colours: weights far from 0
    albedo = torch.rand(1, 2, 3, 4)
    value = smoothness_loss(albedo, image, scale_weights=(1.0,))
    assert value.item() == pytest.approx(naive_single_scale(albedo, image), rel=1e-5)


def test_scales_subsample_by_two_and_are_weighted():
    image, albedo = torch.rand(2, 3, 17, 12), torch.rand(2, 3, 17, 12)
    expected = sum(
        lam * smoothness_loss(albedo[..., :: 2**k, :: 2**k], image[..., :: 2**k, :: 2**k], (1.0,))
        for k, lam in enumerate((1.0, 1 / 2, 1 / 3, 1 / 4))
    )
    torch.testing.assert_close(smoothness_loss(albedo, image), expected)


def test_zero_for_constant_albedo_and_positive_otherwise():
    image = torch.rand(2, 3, 16, 16)
    assert smoothness_loss(torch.full((2, 3, 16, 16), 0.7), image).item() == 0.0
    flat = torch.full((2, 3, 16, 16), 0.5)
    assert smoothness_loss(torch.rand(2, 3, 16, 16), flat).item() > 0.01


def test_edges_of_the_image_are_not_smoothed():
    """An albedo edge along an image edge costs much less than one inside a flat region."""
    image = torch.full((1, 3, 16, 16), 0.2)
    image[..., 8:] = 0.8
    edge_along = torch.zeros(1, 3, 16, 16)
    edge_along[..., 8:] = 1.0
    edge_across = edge_along.transpose(-1, -2)
    along = smoothness_loss(edge_along, image)
    across = smoothness_loss(edge_across, image)
    assert along.item() < 1e-3 * across.item()


def test_no_gradient_through_the_weights():
    image = torch.rand(1, 3, 16, 16, requires_grad=True)
    albedo = torch.rand(1, 3, 16, 16, requires_grad=True)
    g_albedo, g_image = torch.autograd.grad(
        smoothness_loss(albedo, image), [albedo, image], allow_unused=True
    )
    assert g_image is None
    assert g_albedo.abs().sum() > 0


def test_gradcheck():
    albedo = torch.rand(1, 3, 5, 6, dtype=torch.float64, requires_grad=True)
    image = torch.rand(1, 3, 5, 6, dtype=torch.float64) * 0.1 + 0.45
    assert gradcheck(lambda a: smoothness_loss(a, image, scale_weights=(1.0, 0.5)), (albedo,))


@pytest.mark.parametrize("reduction", ["mean", "sum", "none"])
def test_reductions_and_module_equals_function(reduction):
    image, albedo = torch.rand(3, 3, 16, 16), torch.rand(3, 3, 16, 16)
    none = smoothness_loss(albedo, image, reduction="none")
    assert none.shape == (3,)
    torch.testing.assert_close(smoothness_loss(albedo, image), none.mean())
    torch.testing.assert_close(smoothness_loss(albedo, image, reduction="sum"), none.sum())
    torch.testing.assert_close(
        SmoothnessLoss(reduction=reduction)(albedo, image),
        smoothness_loss(albedo, image, reduction=reduction),
    )
    module = SmoothnessLoss(scale_weights=(1.0, 0.5), sigma_chroma=0.1, reduction=reduction)
    torch.testing.assert_close(
        module(albedo, image),
        smoothness_loss(albedo, image, (1.0, 0.5), sigma_chroma=0.1, reduction=reduction),
    )


def test_invalid_inputs():
    image = torch.rand(1, 3, 16, 16)
    with pytest.raises(
        ValueError, match=r"image must have shape \(B, 3, H, W\), got \(1, 1, 16, 16\)"
    ):
        smoothness_loss(image, torch.rand(1, 1, 16, 16))
    with pytest.raises(ValueError, match=r"\(1, 3, 16, 16\) and \(1, 3, 16, 8\)"):
        smoothness_loss(torch.rand(1, 3, 16, 8), image)
    with pytest.raises(ValueError, match=r"4 scales needs H or W > 8.*\(1, 3, 8, 8\)"):
        smoothness_loss(torch.rand(1, 3, 8, 8), torch.rand(1, 3, 8, 8))
    for shape in [(1, 3, 9, 9), (1, 3, 8, 9), (1, 3, 1, 9)]:
        assert torch.isfinite(smoothness_loss(torch.rand(shape), torch.rand(shape)))
    with pytest.raises(ValueError, match="at least one scale"):
        SmoothnessLoss(scale_weights=())
