import math

import pytest
import torch
from torch.autograd import gradcheck

from liet.losses import AlbedoAlignmentLoss
from liet.losses.functional import albedo_alignment_loss

OPTIONS = [
    dict(),
    dict(masked_statistics=True),
    dict(instance_norm=False),
    dict(grayscale=False),
    dict(instance_norm=False, masked_statistics=True),
]


def random_mask(shape=(2, 1, 8, 8), p=0.5):
    mask = (torch.rand(shape) < p).float()
    mask[:, :, 0, 0] = 1.0  # at least one valid pixel per sample
    mask[:, :, 0, 1] = 1.0
    return mask


def test_instance_norm_by_hand():
    a_img = torch.tensor([[[[0.0, 1.0]]]])
    a_lidar = torch.tensor([[[[1.0, 0.0]]]])
    mask = torch.ones(1, 1, 1, 2)
    # In([0, 1]) = [-0.5, 0.5] / sqrt(0.25 + eps), In([1, 0]) its negative
    expected = 1.0 / math.sqrt(0.25 + 1e-5)
    assert albedo_alignment_loss(a_img, a_lidar, mask).item() == pytest.approx(expected)
    value = albedo_alignment_loss(a_img, a_lidar, mask, eps=0.75)
    assert value.item() == pytest.approx(1.0)


def test_grayscale_by_hand():
    red = torch.tensor([1.0, 0.0, 0.0]).reshape(1, 3, 1, 1)
    green = torch.tensor([0.0, 1.0, 0.0]).reshape(1, 3, 1, 1)
    mask = torch.ones(1, 1, 1, 1)
    gray = albedo_alignment_loss(red, green, mask, instance_norm=False)
    assert gray.item() == pytest.approx(abs(0.299 - 0.587), abs=1e-6)
    rgb = albedo_alignment_loss(red, green, mask, instance_norm=False, grayscale=False)
    assert rgb.item() == pytest.approx(2.0 / 3.0)


def test_masked_statistics_by_hand():
    a_img = torch.tensor([[[[0.0, 1.0, 0.3]]]])
    a_lidar = torch.tensor([[[[0.0, 0.5, 0.9]]]])
    mask = torch.tensor([[[[1.0, 1.0, 0.0]]]])
    # masked pixels: [0, 1] vs [0, 0.5] -> both normalise to [-1, 1] (eps tiny)
    value = albedo_alignment_loss(a_img, a_lidar, mask, masked_statistics=True, eps=1e-12)
    assert value.item() == pytest.approx(0.0, abs=1e-6)
    # unmasked statistics see [0, 1, 0] vs [0, 0.5, 0]: equal after normalisation, too
    value = albedo_alignment_loss(a_img, a_lidar, mask, eps=1e-12)
    assert value.item() == pytest.approx(0.0, abs=1e-6)
    # without instance norm: mean over masked pixels of |[0, 1] - [0, 0.5]| = 0.25
    value = albedo_alignment_loss(a_img, a_lidar, mask, instance_norm=False, masked_statistics=True)
    assert value.item() == pytest.approx(0.25)
    # ... and over all 3 pixels: 0.5 / 3
    value = albedo_alignment_loss(a_img, a_lidar, mask, instance_norm=False)
    assert value.item() == pytest.approx(0.5 / 3)


@pytest.mark.parametrize("scale, shift", [(2.0, 0.1), (0.3, -0.05), (1.0, 0.4)])
def test_invariant_to_positive_affine_change_with_full_mask(scale, shift):
    a_img = torch.rand(2, 3, 8, 8)
    mask = torch.ones(2, 1, 8, 8)
    a_lidar = scale * a_img + shift
    for masked in (False, True):
        value = albedo_alignment_loss(a_img, a_lidar, mask, masked_statistics=masked, eps=1e-10)
        assert value.item() < 1e-4
    assert albedo_alignment_loss(a_img, -a_img, mask).item() > 0.5
    assert albedo_alignment_loss(a_img, a_lidar, mask, instance_norm=False).item() > 1e-2


def test_masked_statistics_make_any_mask_affine_invariant():
    a_img, mask = torch.rand(2, 3, 8, 8), random_mask()
    a_lidar = 2.0 * a_img + 0.3
    value = albedo_alignment_loss(a_img, a_lidar, mask, masked_statistics=True, eps=1e-10)
    assert value.item() < 1e-4
    # with statistics over all pixels, the shift of the masked pixels only is visible
    assert albedo_alignment_loss(a_img, a_lidar, mask, eps=1e-10).item() > 1e-2


def test_invariant_to_a_hue_change_that_keeps_luminance():
    a_img = torch.rand(2, 3, 8, 8) * 0.5 + 0.25
    v = torch.tensor([0.587, -0.299, 0.0]).reshape(1, 3, 1, 1)  # BT.601 luma of v is 0
    a_lidar = a_img + 0.3 * v * torch.rand(2, 1, 8, 8)
    mask = random_mask()
    for masked in (False, True):
        value = albedo_alignment_loss(a_img, a_lidar, mask, masked_statistics=masked)
        assert value.item() < 1e-5
        rgb = albedo_alignment_loss(a_img, a_lidar, mask, masked_statistics=masked, grayscale=False)
        assert rgb.item() > 1e-2


@pytest.mark.parametrize("options", OPTIONS)
def test_independent_of_masked_out_pixels(options):
    a_img, a_lidar, mask = torch.rand(2, 3, 8, 8), torch.rand(2, 3, 8, 8), random_mask()
    off = 1.0 - mask
    changed_img = a_img + off * torch.rand(2, 3, 8, 8)
    changed_lidar = a_lidar * mask + off * torch.rand(2, 3, 8, 8)
    torch.testing.assert_close(
        albedo_alignment_loss(a_img, a_lidar, mask, **options),
        albedo_alignment_loss(changed_img, changed_lidar, mask, **options),
    )
    # but not of the masked-in ones
    changed = a_img + mask * 0.5 * torch.rand(2, 3, 8, 8)
    assert not torch.allclose(
        albedo_alignment_loss(a_img, a_lidar, mask, **options),
        albedo_alignment_loss(changed, a_lidar, mask, **options),
    )


@pytest.mark.parametrize("options", OPTIONS)
def test_no_gradient_reaches_the_lidar_path(options):
    a_img = torch.rand(2, 3, 8, 8, requires_grad=True)
    a_lidar = torch.rand(2, 3, 8, 8, requires_grad=True)
    albedo_alignment_loss(a_img, a_lidar, random_mask(), **options).backward()
    assert a_lidar.grad is None
    assert a_img.grad is not None and a_img.grad.abs().sum() > 0


@pytest.mark.parametrize("options", OPTIONS)
def test_empty_mask_gives_zero_and_a_zero_finite_gradient(options):
    a_img = torch.rand(2, 3, 8, 8, requires_grad=True)
    mask = torch.zeros(2, 1, 8, 8)
    value = albedo_alignment_loss(a_img, torch.rand(2, 3, 8, 8), mask, **options)
    assert value.item() == 0.0
    value.backward()
    assert torch.isfinite(a_img.grad).all() and (a_img.grad == 0).all()


@pytest.mark.parametrize("masked", [False, True])
def test_empty_mask_gradcheck(masked):
    a_img = torch.rand(1, 3, 3, 3, dtype=torch.float64, requires_grad=True)
    a_lidar = torch.rand(1, 3, 3, 3, dtype=torch.float64)
    mask = torch.zeros(1, 1, 3, 3, dtype=torch.float64)
    assert gradcheck(
        lambda a: albedo_alignment_loss(a, a_lidar, mask, masked_statistics=masked), (a_img,)
    )


def test_one_empty_sample_in_a_batch():
    a_img, a_lidar = torch.rand(2, 3, 8, 8), torch.rand(2, 3, 8, 8)
    mask = random_mask()
    mask[1] = 0.0
    both = albedo_alignment_loss(a_img, a_lidar, mask, masked_statistics=True)
    first = albedo_alignment_loss(a_img[:1], a_lidar[:1], mask[:1], masked_statistics=True)
    torch.testing.assert_close(both, first)  # pooled over the masked pixels of the batch


@pytest.mark.parametrize("options", OPTIONS)
def test_gradcheck(options):
    a_img = torch.rand(2, 3, 3, 4, dtype=torch.float64, requires_grad=True)
    a_lidar = torch.rand(2, 3, 3, 4, dtype=torch.float64)
    mask = random_mask((2, 1, 3, 4)).double()
    assert gradcheck(lambda a: albedo_alignment_loss(a, a_lidar, mask, **options), (a_img,))


def test_gray_inputs_and_bool_masks():
    g_img, g_lidar = torch.rand(2, 1, 8, 8), torch.rand(2, 1, 8, 8)
    mask = random_mask()
    torch.testing.assert_close(
        albedo_alignment_loss(g_img, g_lidar, mask),
        albedo_alignment_loss(g_img.expand(2, 3, 8, 8), g_lidar.expand(2, 3, 8, 8), mask),
    )
    torch.testing.assert_close(
        albedo_alignment_loss(g_img, g_lidar, mask.bool()),
        albedo_alignment_loss(g_img, g_lidar, mask),
    )


@pytest.mark.parametrize("options", OPTIONS)
def test_reductions_and_module_equals_function(options):
    a_img, a_lidar, mask = torch.rand(2, 3, 8, 8), torch.rand(2, 3, 8, 8), random_mask()
    none = albedo_alignment_loss(a_img, a_lidar, mask, reduction="none", **options)
    channels = 3 if options.get("grayscale") is False else 1
    assert none.shape == (2, channels, 8, 8)
    torch.testing.assert_close(
        albedo_alignment_loss(a_img, a_lidar, mask, reduction="sum", **options), none.sum()
    )
    mean = albedo_alignment_loss(a_img, a_lidar, mask, **options)
    if options.get("masked_statistics"):
        assert (none * (1 - mask)).abs().sum() == 0
        torch.testing.assert_close(mean, none.sum() / (mask.sum() * channels))
    else:
        torch.testing.assert_close(mean, none.mean())
    for reduction in ("mean", "sum", "none"):
        torch.testing.assert_close(
            AlbedoAlignmentLoss(**options, reduction=reduction)(a_img, a_lidar, mask),
            albedo_alignment_loss(a_img, a_lidar, mask, reduction=reduction, **options),
        )


def test_invalid_inputs():
    x, mask = torch.rand(1, 3, 4, 4), torch.ones(1, 1, 4, 4)
    with pytest.raises(ValueError, match=r"\(B, 3, H, W\) or \(B, 1, H, W\), got \(1, 2, 4, 4\)"):
        albedo_alignment_loss(torch.rand(1, 2, 4, 4), torch.rand(1, 2, 4, 4), mask)
    with pytest.raises(ValueError, match=r"\(1, 3, 4, 4\) and \(1, 1, 4, 4\)"):
        albedo_alignment_loss(x, torch.rand(1, 1, 4, 4), mask)
    with pytest.raises(
        ValueError, match=r"mask must have shape \(B, 1, H, W\), got \(1, 3, 4, 4\)"
    ):
        albedo_alignment_loss(x, x, torch.ones(1, 3, 4, 4))
    with pytest.raises(ValueError, match=r"\(1, 3, 4, 4\) and \(1, 1, 4, 5\)"):
        albedo_alignment_loss(x, x, torch.ones(1, 1, 4, 5))
    with pytest.raises(ValueError, match="eps"):
        AlbedoAlignmentLoss(eps=0.0)
    with pytest.raises(ValueError, match="reduction"):
        albedo_alignment_loss(x, x, mask, reduction="max")
