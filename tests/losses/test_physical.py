import pytest
import torch
from torch.autograd import gradcheck

from liet.losses import PhysicalLoss
from liet.losses.functional import physical_loss


def test_values_by_hand():
    image = torch.tensor([[[[0.5, 0.2]]]])
    albedo = torch.tensor([[[[0.8, 0.5]]]])
    shade = torch.tensor([[[[0.5, 1.0]]]])
    # |0.5 - 0.4| = 0.1, |0.2 - 0.5| = 0.3
    assert physical_loss(image, albedo, shade).item() == pytest.approx(0.2)
    assert physical_loss(image, albedo, shade, reduction="sum").item() == pytest.approx(0.4)
    torch.testing.assert_close(
        physical_loss(image, albedo, shade, reduction="none"), torch.tensor([[[[0.1, 0.3]]]])
    )


def test_exact_decomposition_is_zero():
    albedo, shade = torch.rand(2, 3, 8, 8), torch.rand(2, 3, 8, 8)
    assert physical_loss(albedo * shade, albedo, shade).item() == 0.0
    assert physical_loss(albedo * shade, shade, albedo.flip(-1)).item() > 0.01


def test_gray_shade_or_albedo_broadcasts():
    image, albedo, shade = torch.rand(2, 3, 4, 4), torch.rand(2, 3, 4, 4), torch.rand(2, 1, 4, 4)
    torch.testing.assert_close(
        physical_loss(image, albedo, shade), physical_loss(image, albedo, shade.expand(2, 3, 4, 4))
    )
    torch.testing.assert_close(
        physical_loss(image, shade, albedo), physical_loss(image, shade.expand(2, 3, 4, 4), albedo)
    )


@pytest.mark.parametrize("reduction", ["mean", "sum", "none"])
def test_module_equals_function(reduction):
    x = torch.rand(3, 2, 3, 4, 4)
    torch.testing.assert_close(PhysicalLoss(reduction)(*x), physical_loss(*x, reduction=reduction))


def test_invalid_shapes():
    image = torch.rand(1, 3, 4, 4)
    with pytest.raises(ValueError, match=r"albedo must have 1 or 3 channels.*\(1, 2, 4, 4\)"):
        physical_loss(image, torch.rand(1, 2, 4, 4), image)
    with pytest.raises(ValueError, match=r"\(1, 3, 4, 4\) and \(1, 3, 4, 5\)"):
        physical_loss(image, image, torch.rand(1, 3, 4, 5))
    with pytest.raises(ValueError, match=r"\(1, 3, 4, 4\) and \(2, 3, 4, 4\)"):
        physical_loss(image, torch.rand(2, 3, 4, 4), image)
    with pytest.raises(ValueError, match=r"image must have shape \(B, C, H, W\), got \(3, 4, 4\)"):
        physical_loss(image[0], image, image)


def test_gradcheck():
    x = [torch.rand(1, 3, 3, 3, dtype=torch.float64, requires_grad=True) for _ in range(3)]
    assert gradcheck(physical_loss, tuple(x))
