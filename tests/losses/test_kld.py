import math

import pytest
import torch
import torch.nn.functional as F
from torch.autograd import gradcheck

from liet.losses import KLDLoss
from liet.losses.functional import kld_loss


def log_softmax(values: list[float]) -> list[float]:
    lse = math.log(sum(math.exp(v) for v in values))
    return [v - lse for v in values]


def test_l1_log_by_hand():
    pred, ref = [0.0, 1.0, -1.0], [2.0, 0.0, 0.5]
    lp, lr = log_softmax(pred), log_softmax(ref)
    expected = sum(abs(a - b) for a, b in zip(lp, lr)) / 3
    value = kld_loss(torch.tensor([pred]), torch.tensor([ref]))
    assert value.item() == pytest.approx(expected, rel=1e-6)


def test_kl_mode_by_hand():
    pred, ref = [0.0, 0.0], [0.0, 2.0]
    lp, lr = log_softmax(pred), log_softmax(ref)
    expected = sum(math.exp(b) * (b - a) for a, b in zip(lp, lr))
    value = kld_loss(torch.tensor([pred]), torch.tensor([ref]), mode="kl")
    assert value.item() == pytest.approx(expected, rel=1e-6)
    p, r = torch.randn(4, 6, 1, 1), torch.randn(4, 6, 1, 1)
    reference = F.kl_div(p.log_softmax(1), r.log_softmax(1), log_target=True, reduction="batchmean")
    torch.testing.assert_close(kld_loss(p, r, mode="kl"), reference)


@pytest.mark.parametrize("mode", ["l1_log", "kl"])
@pytest.mark.parametrize("shape", [(3, 8), (3, 8, 1, 1)])
def test_zero_when_codes_differ_by_a_constant_per_sample(mode, shape):
    p = torch.randn(shape)
    offset = torch.tensor([5.0, -3.0, 100.0]).reshape(3, *([1] * (len(shape) - 1)))
    assert kld_loss(p, p + offset, mode=mode).abs().item() < 1e-5
    assert kld_loss(p, p * 2.0, mode=mode).item() > 1e-2


@pytest.mark.parametrize("mode", ["l1_log", "kl"])
def test_finite_for_extreme_inputs(mode):
    pred = torch.tensor([[1e30, -1e30, 0.0], [50.0, -80.0, 1e4]], requires_grad=True)
    ref = torch.tensor([[-1e30, 1e30, 0.0], [0.0, 0.0, 0.0]])
    value = kld_loss(pred, ref, mode=mode)
    assert torch.isfinite(value)
    value.backward()
    assert torch.isfinite(pred.grad).all()


def test_reductions():
    p, r = torch.randn(2, 5), torch.randn(2, 5)
    none = kld_loss(p, r, reduction="none")
    assert none.shape == (2, 5)
    torch.testing.assert_close(kld_loss(p, r), none.mean())
    torch.testing.assert_close(kld_loss(p, r, reduction="sum"), none.sum())
    kl_none = kld_loss(p, r, mode="kl", reduction="none")
    assert kl_none.shape == (2,)
    torch.testing.assert_close(kld_loss(p, r, mode="kl"), kl_none.mean())
    torch.testing.assert_close(kld_loss(p, r, mode="kl", reduction="sum"), kl_none.sum())


def test_pairs_are_summed_and_module_equals_function():
    p_ri, p_r, p_si, p_s = torch.randn(4, 2, 8, 1, 1).unbind(0)
    pairs = [(p_ri, p_r), (p_si, p_s)]
    torch.testing.assert_close(kld_loss(pairs), kld_loss(p_ri, p_r) + kld_loss(p_si, p_s))
    for mode in ("l1_log", "kl"):
        for reduction in ("mean", "sum", "none"):
            torch.testing.assert_close(
                KLDLoss(mode, reduction)(pairs), kld_loss(pairs, mode=mode, reduction=reduction)
            )


def test_invalid_inputs():
    with pytest.raises(ValueError, match=r"\(2, 8, 1, 1\) and \(2, 8\)"):
        kld_loss(torch.zeros(2, 8, 1, 1), torch.zeros(2, 8))
    with pytest.raises(ValueError, match=r"\(2, 8, 2, 2\)"):
        kld_loss(torch.zeros(2, 8, 2, 2), torch.zeros(2, 8, 2, 2))
    with pytest.raises(ValueError, match="at least 2 style channels"):
        kld_loss(torch.zeros(2, 1), torch.zeros(2, 1))
    with pytest.raises(ValueError, match="mode"):
        KLDLoss(mode="js")


@pytest.mark.parametrize("mode", ["l1_log", "kl"])
def test_gradcheck(mode):
    p = torch.randn(2, 4, 1, 1, dtype=torch.float64, requires_grad=True)
    r = torch.randn(2, 4, 1, 1, dtype=torch.float64, requires_grad=True)
    assert gradcheck(lambda a, b: kld_loss(a, b, mode=mode), (p, r))
