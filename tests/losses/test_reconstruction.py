import pytest
import torch
from torch.autograd import gradcheck

from liet.losses import (
    ContentReconstructionLoss,
    ImageReconstructionLoss,
    StyleReconstructionLoss,
)
from liet.losses.functional import (
    content_reconstruction_loss,
    image_reconstruction_loss,
    style_reconstruction_loss,
)

PAIRS = [
    (ImageReconstructionLoss, image_reconstruction_loss, (2, 3, 4, 4)),
    (StyleReconstructionLoss, style_reconstruction_loss, (2, 8, 1, 1)),
    (ContentReconstructionLoss, content_reconstruction_loss, (2, 16, 2, 2)),
]


def test_image_values_by_hand():
    pred = torch.tensor([[[[0.0, 0.5], [1.0, 0.25]]]])
    target = torch.ones(1, 1, 2, 2)
    # |diffs| = 1, 0.5, 0, 0.75
    assert image_reconstruction_loss(pred, target).item() == pytest.approx(2.25 / 4)
    assert image_reconstruction_loss(pred, target, reduction="sum").item() == pytest.approx(2.25)
    torch.testing.assert_close(
        image_reconstruction_loss(pred, target, reduction="none"),
        torch.tensor([[[[1.0, 0.5], [0.0, 0.75]]]]),
    )


def test_pairs_are_summed_and_may_differ_in_shape():
    image, image_rec = torch.zeros(1, 3, 4, 4), torch.full((1, 3, 4, 4), 0.5)
    lidar, lidar_rec = torch.zeros(1, 1, 4, 4), torch.full((1, 1, 4, 4), 0.25)
    total = image_reconstruction_loss([(image_rec, image), (lidar_rec, lidar)])
    assert total.item() == pytest.approx(0.75)
    summed = image_reconstruction_loss([(image_rec, image), (lidar_rec, lidar)], reduction="sum")
    assert summed.item() == pytest.approx(0.5 * 48 + 0.25 * 16)


def test_none_reduction_over_pairs():
    a, b = torch.zeros(1, 2, 2, 2), torch.ones(1, 2, 2, 2)
    out = content_reconstruction_loss([(a, b), (a, 2 * b)], reduction="none")
    torch.testing.assert_close(out, torch.full((1, 2, 2, 2), 3.0))
    with pytest.raises(ValueError, match=r"\(1, 2, 2, 2\).*\(1, 1, 2, 2\)"):
        content_reconstruction_loss(
            [(a, b), (torch.zeros(1, 1, 2, 2), torch.ones(1, 1, 2, 2))], reduction="none"
        )


@pytest.mark.parametrize("module_cls, fn, shape", PAIRS)
@pytest.mark.parametrize("reduction", ["mean", "sum", "none"])
def test_module_equals_function(module_cls, fn, shape, reduction):
    p, t = torch.rand(shape), torch.rand(shape)
    torch.testing.assert_close(module_cls(reduction)(p, t), fn(p, t, reduction=reduction))
    pairs = [(p, t), (t, p * 0.5)]
    torch.testing.assert_close(module_cls(reduction)(pairs), fn(pairs, reduction=reduction))


def test_style_codes_accept_flat_and_4d():
    a, b = torch.zeros(3, 8), torch.full((3, 8), -2.0)
    assert style_reconstruction_loss(a, b).item() == 2.0
    assert style_reconstruction_loss(a[..., None, None], b[..., None, None]).item() == 2.0


def test_invalid_shapes_raise_naming_them():
    with pytest.raises(ValueError, match=r"\(1, 3, 4, 4\) and \(1, 3, 4, 5\)"):
        image_reconstruction_loss(torch.zeros(1, 3, 4, 4), torch.zeros(1, 3, 4, 5))
    with pytest.raises(ValueError, match=r"\(B, C, 1, 1\) or \(B, C\).*\(2, 8, 2, 2\)"):
        style_reconstruction_loss(torch.zeros(2, 8, 2, 2), torch.zeros(2, 8, 2, 2))
    with pytest.raises(ValueError, match=r"\(3, 4, 4\)"):
        content_reconstruction_loss(torch.zeros(3, 4, 4), torch.zeros(3, 4, 4))
    with pytest.raises(ValueError, match=r"prediction\[1\]"):
        image_reconstruction_loss(
            [(torch.zeros(1, 3, 4, 4),) * 2, (torch.zeros(4, 4), torch.zeros(4, 4))]
        )


def test_invalid_calls():
    x = torch.zeros(1, 3, 4, 4)
    with pytest.raises(TypeError, match="target"):
        image_reconstruction_loss(x)
    with pytest.raises(TypeError, match="not a sequence and a target"):
        image_reconstruction_loss([(x, x)], x)
    with pytest.raises(ValueError, match="empty"):
        image_reconstruction_loss([])
    with pytest.raises(TypeError, match="pair"):
        image_reconstruction_loss([(x, x, x)])
    with pytest.raises(ValueError, match="reduction"):
        ImageReconstructionLoss("average")
    with pytest.raises(TypeError, match="floating"):
        image_reconstruction_loss(x.long(), x.long())


@pytest.mark.parametrize("fn, shape", [(f, s) for _, f, s in PAIRS])
def test_gradcheck(fn, shape):
    p = torch.rand(shape, dtype=torch.float64, requires_grad=True)
    t = torch.rand(shape, dtype=torch.float64, requires_grad=True)
    assert gradcheck(lambda a, b: fn([(a, b), (b, a * 0.3)]), (p, t))
