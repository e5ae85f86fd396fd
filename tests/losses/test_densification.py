import pytest
import torch
from torch.autograd import gradcheck

from liet.losses import DensificationLoss
from liet.losses.functional import densification_loss


def test_values_by_hand():
    prediction = torch.tensor([[[[0.5, 0.5, 0.5, 0.1]]]])
    target = torch.tensor([[[[1.0, 0.0, 0.9, 0.0]]]])
    held_out = torch.tensor([[[[1.0, 1.0, 0.0, 1.0]]]])
    assert densification_loss(prediction, target, held_out).item() == pytest.approx(1.1 / 3)
    total = densification_loss(prediction, target, held_out, reduction="sum")
    assert total.item() == pytest.approx(1.1)
    torch.testing.assert_close(
        densification_loss(prediction, target, held_out, reduction="none"),
        torch.tensor([[[[0.5, 0.5, 0.0, 0.1]]]]),
    )


def test_only_held_out_points_count():
    prediction, target = torch.rand(2, 1, 8, 8), torch.rand(2, 1, 8, 8)
    held_out = torch.rand(2, 1, 8, 8) > 0.7
    other = torch.where(held_out, target, torch.rand(2, 1, 8, 8))
    torch.testing.assert_close(
        densification_loss(prediction, target, held_out),
        densification_loss(prediction, other, held_out),
    )


def test_empty_mask():
    prediction = torch.rand(2, 1, 8, 8, requires_grad=True)
    value = densification_loss(prediction, torch.rand(2, 1, 8, 8), torch.zeros(2, 1, 8, 8))
    assert value.item() == 0.0
    value.backward()
    assert torch.isfinite(prediction.grad).all() and (prediction.grad == 0).all()


def test_channel_mask_and_broadcast_mask():
    prediction, target = torch.rand(1, 2, 4, 4), torch.rand(1, 2, 4, 4)
    mask = (torch.rand(1, 1, 4, 4) > 0.5).float()
    mask[..., 0, 0] = 1.0
    torch.testing.assert_close(
        densification_loss(prediction, target, mask),
        densification_loss(prediction, target, mask.expand(1, 2, 4, 4)),
    )


@pytest.mark.parametrize("reduction", ["mean", "sum", "none"])
def test_module_equals_function(reduction):
    p, t, m = torch.rand(2, 1, 4, 4), torch.rand(2, 1, 4, 4), torch.rand(2, 1, 4, 4) > 0.5
    torch.testing.assert_close(
        DensificationLoss(reduction)(p, t, m), densification_loss(p, t, m, reduction)
    )


def test_gradcheck():
    p = torch.rand(1, 1, 4, 4, dtype=torch.float64, requires_grad=True)
    t = torch.rand(1, 1, 4, 4, dtype=torch.float64, requires_grad=True)
    mask = (torch.rand(1, 1, 4, 4) > 0.5).double()
    assert gradcheck(lambda a, b: densification_loss(a, b, mask), (p, t))


def test_invalid_inputs():
    p = torch.rand(1, 1, 4, 4)
    with pytest.raises(ValueError, match=r"\(1, 1, 4, 4\) and \(1, 1, 4, 5\)"):
        densification_loss(p, torch.rand(1, 1, 4, 5), torch.ones(1, 1, 4, 4))
    with pytest.raises(ValueError, match=r"mask must have 1 or 1 channels.*\(1, 2, 4, 4\)"):
        densification_loss(p, p, torch.ones(1, 2, 4, 4))
    with pytest.raises(ValueError, match=r"\(1, 1, 4, 4\) and \(2, 1, 4, 4\)"):
        densification_loss(p, p, torch.ones(2, 1, 4, 4))
