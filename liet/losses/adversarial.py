"""Adversarial loss ``L_adv`` (LIET eq. 4) for single- and multi-scale discriminators.

Discriminator outputs are raw scores (no sigmoid), either one tensor or the list of
per-scale maps of a multi-scale discriminator. Each map is averaged and the scales are
summed. Two modes:

``"lsgan"`` (default, the reference's, Mao et al. 2017)
    real target: ``mean((D - 1)^2)``, fake target: ``mean(D^2)``.
``"nsgan"`` (the log-likelihood form written in eq. 4, from logits)
    real target: ``mean(softplus(-D)) = -mean(log sigmoid(D))``,
    fake target: ``mean(softplus(D)) = -mean(log(1 - sigmoid(D)))``.
    The generator uses the non-saturating form ``-log sigmoid(D(fake))``.

The discriminator minimises ``loss(D(fake), fake) + loss(D(real), real)``, the generator
minimises ``loss(D(fake), real)``. Detach the fake images before the discriminator step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import torch.nn.functional as F
from torch import Tensor, nn

from liet.losses._utils import check_choice, check_floating, check_tensor

__all__ = [
    "AdversarialLoss",
    "adversarial_discriminator_loss",
    "adversarial_generator_loss",
    "adversarial_loss",
]

GanMode = Literal["lsgan", "nsgan"]
_MODES = ("lsgan", "nsgan")

Outputs = Tensor | Sequence[Tensor]


def _as_scales(outputs: Outputs, name: str) -> list[Tensor]:
    if isinstance(outputs, Tensor):
        scales = [outputs]
    elif isinstance(outputs, Sequence) and not isinstance(outputs, (str, bytes)):
        scales = list(outputs)
        if not scales:
            raise ValueError(f"{name} is an empty sequence of discriminator outputs")
    else:
        raise TypeError(
            f"{name} must be a tensor or a sequence of per-scale tensors, "
            f"got {type(outputs).__name__}"
        )
    for i, s in enumerate(scales):
        label = name if isinstance(outputs, Tensor) else f"{name}[{i}]"
        check_tensor(s, label)
        check_floating(s, label)
        if s.numel() == 0:
            raise ValueError(f"{label} is empty (shape {tuple(s.shape)})")
    return scales


def adversarial_loss(outputs: Outputs, target_real: bool, mode: GanMode = "lsgan") -> Tensor:
    r"""Adversarial loss of discriminator outputs against a real or fake target.

    Args:
        outputs: raw discriminator scores, a tensor of any shape (e.g. ``(B, 1, h, w)``)
            or a sequence of per-scale tensors; each is averaged, the scales are summed.
        target_real: ``True`` to score against the "real" label, ``False`` for "fake".
        mode: ``"lsgan"`` (least squares, labels 1 / 0) or ``"nsgan"`` (binary cross
            entropy on logits, computed stably with ``softplus``).

    Returns:
        A scalar tensor.

    Example:
        >>> import torch
        >>> adversarial_loss(torch.tensor([0.5, 1.5]), target_real=True)
        tensor(0.2500)
        >>> adversarial_loss([torch.zeros(1, 1, 2, 2), torch.zeros(1, 1, 1, 1)], False, "nsgan")
        tensor(1.3863)
    """
    check_choice(mode, "mode", _MODES)
    total: Tensor | None = None
    for d in _as_scales(outputs, "outputs"):
        if mode == "lsgan":
            term = (d - 1.0).square().mean() if target_real else d.square().mean()
        else:
            term = F.softplus(-d).mean() if target_real else F.softplus(d).mean()
        total = term if total is None else total + term
    assert total is not None
    return total


def adversarial_generator_loss(fake_outputs: Outputs, mode: GanMode = "lsgan") -> Tensor:
    """Generator side of ``L_adv``: the discriminator's scores of generated samples vs "real".

    ``lsgan``: ``sum_k mean((D_k(fake) - 1)^2)``; ``nsgan``: ``sum_k mean(softplus(-D_k(fake)))``
    (non-saturating).

    Args:
        fake_outputs: discriminator outputs on generated samples (tensor or per-scale list),
            with the generator's graph attached.
        mode: ``"lsgan"`` | ``"nsgan"``.

    Example:
        >>> import torch
        >>> adversarial_generator_loss([torch.zeros(1, 1, 4, 4), torch.full((1, 1, 2, 2), 3.0)])
        tensor(5.)
    """
    return adversarial_loss(fake_outputs, True, mode)


def adversarial_discriminator_loss(
    fake_outputs: Outputs, real_outputs: Outputs, mode: GanMode = "lsgan"
) -> Tensor:
    """Discriminator side of ``L_adv``: fake samples vs "fake" plus real samples vs "real".

    ``lsgan``: ``sum_k mean(D_k(fake)^2) + sum_k mean((D_k(real) - 1)^2)``;
    ``nsgan``: ``sum_k mean(softplus(D_k(fake))) + sum_k mean(softplus(-D_k(real)))``.

    Args:
        fake_outputs: discriminator outputs on generated samples (computed from detached
            samples), tensor or per-scale list.
        real_outputs: discriminator outputs on real samples, tensor or per-scale list.
        mode: ``"lsgan"`` | ``"nsgan"``.

    Example:
        >>> import torch
        >>> adversarial_discriminator_loss(torch.full((2, 1, 3, 3), 0.5), torch.ones(2, 1, 3, 3))
        tensor(0.2500)
    """
    return adversarial_loss(fake_outputs, False, mode) + adversarial_loss(real_outputs, True, mode)


class AdversarialLoss(nn.Module):
    """Module form of the adversarial loss ``L_adv`` (LIET eq. 4).

    ``loss(outputs, target_real)`` scores outputs against one label; the two sides of the
    game are :meth:`generator` and :meth:`discriminator`.

    Args:
        mode: ``"lsgan"`` (default, the reference's) | ``"nsgan"`` (eq. 4's log form).

    Example:
        >>> import torch
        >>> gan = AdversarialLoss("lsgan")
        >>> fake, real = [torch.zeros(1, 1, 4, 4)], [torch.ones(1, 1, 4, 4)]
        >>> gan.discriminator(fake, real), gan.generator(fake)
        (tensor(0.), tensor(1.))
    """

    def __init__(self, mode: GanMode = "lsgan") -> None:
        super().__init__()
        check_choice(mode, "mode", _MODES)
        self.mode = mode

    def forward(self, outputs: Outputs, target_real: bool) -> Tensor:
        return adversarial_loss(outputs, target_real, self.mode)

    def generator(self, fake_outputs: Outputs) -> Tensor:
        """Generator loss, see :func:`adversarial_generator_loss`."""
        return adversarial_generator_loss(fake_outputs, self.mode)

    def discriminator(self, fake_outputs: Outputs, real_outputs: Outputs) -> Tensor:
        """Discriminator loss, see :func:`adversarial_discriminator_loss`."""
        return adversarial_discriminator_loss(fake_outputs, real_outputs, self.mode)

    def undecided(self, outputs: Outputs) -> float:
        """The discriminator loss of a discriminator that cannot tell real from fake, for
        outputs with the scales of ``outputs``: the best constant score, 1/2 per scale for
        ``lsgan`` (score 0.5), ``2 ln 2`` per scale for ``nsgan`` (logit 0). A discriminator
        loss far below it means the discriminator separates the two with confidence.

        Example:
            >>> import torch
            >>> AdversarialLoss().undecided([torch.zeros(1, 1, 4, 4)] * 3)
            1.5
        """
        per_scale = 0.5 if self.mode == "lsgan" else 2.0 * math.log(2.0)
        return per_scale * len(_as_scales(outputs, "outputs"))

    def extra_repr(self) -> str:
        return f"mode={self.mode!r}"
