import math

import pytest
import torch
import torch.nn.functional as F
from torch.autograd import gradcheck

from liet.losses import AdversarialLoss
from liet.losses.functional import (
    adversarial_discriminator_loss,
    adversarial_generator_loss,
    adversarial_loss,
)


def softplus(x: float) -> float:
    return math.log1p(math.exp(x))


def test_lsgan_by_hand():
    fake = torch.tensor([[0.5, -1.0]])
    real = torch.tensor([[2.0, 1.0]])
    # G: mean((D(fake) - 1)^2) = (0.25 + 4) / 2
    assert adversarial_generator_loss(fake).item() == pytest.approx(2.125)
    # D: mean(D(fake)^2) + mean((D(real) - 1)^2) = (0.25 + 1) / 2 + (1 + 0) / 2
    assert adversarial_discriminator_loss(fake, real).item() == pytest.approx(1.125)


def test_nsgan_by_hand():
    fake = torch.tensor([0.0, 2.0])
    real = torch.tensor([-1.0, 3.0])
    g = (softplus(-0.0) + softplus(-2.0)) / 2  # -log sigmoid(D(fake))
    d = (softplus(0.0) + softplus(2.0)) / 2 + (softplus(1.0) + softplus(-3.0)) / 2
    assert adversarial_generator_loss(fake, "nsgan").item() == pytest.approx(g)
    assert adversarial_discriminator_loss(fake, real, "nsgan").item() == pytest.approx(d)


def test_nsgan_matches_bce_with_logits_and_log_form():
    d = torch.randn(2, 1, 5, 5)
    ones, zeros = torch.ones_like(d), torch.zeros_like(d)
    torch.testing.assert_close(
        adversarial_loss(d, True, "nsgan"), F.binary_cross_entropy_with_logits(d, ones)
    )
    torch.testing.assert_close(
        adversarial_loss(d, False, "nsgan"), F.binary_cross_entropy_with_logits(d, zeros)
    )
    # eq. 4: log D(real) + log(1 - D(fake)) with D = sigmoid(score); D minimises its negative
    p_fake, p_real = torch.sigmoid(d), torch.sigmoid(d.flip(0))
    eq4 = torch.log(p_real).mean() + torch.log(1 - p_fake).mean()
    torch.testing.assert_close(adversarial_discriminator_loss(d, d.flip(0), "nsgan"), -eq4)


def test_nsgan_is_stable_for_large_logits():
    big = torch.tensor([-200.0, 200.0])
    for target in (True, False):
        value = adversarial_loss(big, target, "nsgan")
        assert torch.isfinite(value)
        assert value.item() == pytest.approx(100.0)
    d = big.clone().requires_grad_()
    adversarial_generator_loss(d, "nsgan").backward()
    assert torch.isfinite(d.grad).all()


@pytest.mark.parametrize("mode", ["lsgan", "nsgan"])
def test_scales_are_summed_with_a_mean_per_scale(mode):
    scales = [torch.randn(2, 1, 8, 8), torch.randn(2, 1, 4, 4), torch.randn(2, 1, 2, 2)]
    reals = [torch.randn(2, 1, 8, 8), torch.randn(2, 1, 4, 4), torch.randn(2, 1, 2, 2)]
    expected_g = sum(adversarial_generator_loss(s, mode) for s in scales)
    torch.testing.assert_close(adversarial_generator_loss(scales, mode), expected_g)
    expected_d = sum(adversarial_discriminator_loss(f, r, mode) for f, r in zip(scales, reals))
    torch.testing.assert_close(adversarial_discriminator_loss(scales, reals, mode), expected_d)
    # a mean per scale, not over all pixels pooled
    pooled = adversarial_generator_loss(torch.cat([s.flatten() for s in scales]), mode)
    assert not torch.allclose(adversarial_generator_loss(scales, mode), pooled)


@pytest.mark.parametrize("mode", ["lsgan", "nsgan"])
def test_module_equals_function(mode):
    fake, real = [torch.randn(1, 1, 4, 4)] * 2, torch.randn(1, 1, 4, 4)
    gan = AdversarialLoss(mode)
    torch.testing.assert_close(gan.generator(fake), adversarial_generator_loss(fake, mode))
    torch.testing.assert_close(
        gan.discriminator(fake, real), adversarial_discriminator_loss(fake, real, mode)
    )
    torch.testing.assert_close(gan(real, False), adversarial_loss(real, False, mode))


def test_invalid_inputs():
    with pytest.raises(ValueError, match="mode"):
        AdversarialLoss("wgan")
    with pytest.raises(ValueError, match="mode"):
        adversarial_loss(torch.zeros(1), True, "hinge")
    with pytest.raises(ValueError, match="empty"):
        adversarial_generator_loss([])
    with pytest.raises(TypeError, match=r"outputs\[1\]"):
        adversarial_generator_loss([torch.zeros(1), 1.0])
    with pytest.raises(TypeError):
        adversarial_generator_loss(0.5)
    with pytest.raises(ValueError, match="empty"):
        adversarial_generator_loss(torch.zeros(0, 1, 2, 2))


@pytest.mark.parametrize("mode", ["lsgan", "nsgan"])
def test_gradcheck(mode):
    a = torch.randn(1, 1, 3, 3, dtype=torch.float64, requires_grad=True)
    b = torch.randn(1, 1, 2, 2, dtype=torch.float64, requires_grad=True)
    assert gradcheck(lambda x, y: adversarial_discriminator_loss([x, y], [y, x], mode), (a, b))
    assert gradcheck(lambda x, y: adversarial_generator_loss([x, y], mode), (a, b))
