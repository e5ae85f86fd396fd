"""Densification loss of IID-LI's LiDAR intensity densification module.

The densification network is trained self-supervised: part of the observed LiDAR points is
hidden from its input and it is scored on those held-out points only, so the task is not
the identity (docs/reference.md sec. 7): ``mean over held-out points of |prediction - target|``.
"""

from __future__ import annotations

from torch import Tensor, nn

from liet.losses._utils import Reduction, check_reduction
from liet.losses.reconstruction import masked_l1_loss

__all__ = ["DensificationLoss", "densification_loss"]


def densification_loss(
    prediction: Tensor, target: Tensor, mask: Tensor, reduction: Reduction = "mean"
) -> Tensor:
    r"""Masked L1 between densified and observed LiDAR intensity on held-out points
    (:func:`~liet.losses.reconstruction.masked_l1_loss` on the held-out mask).

    Args:
        prediction: dense intensity ``(B, C, H, W)`` (``C`` = 1 for LiDAR) in ``[0, 1]``.
        target: the sparse observed intensity, same shape; values off the mask are ignored.
        mask: held-out observed points ``(B, 1, H, W)`` or ``(B, C, H, W)`` in ``{0, 1}``
            (bool accepted).
        reduction: ``"mean"`` (default; over the held-out points of the whole batch) |
            ``"sum"`` | ``"none"`` (the distance map, zero off the mask).

    Returns:
        A scalar, or the distance map for ``reduction="none"``; 0 with a zero gradient when
        the mask is empty.

    Raises:
        ValueError: on non-4-D inputs, ``prediction`` / ``target`` shape mismatch, or a mask
            that does not fit them.

    Example:
        >>> import torch
        >>> prediction = torch.tensor([[[[0.5, 0.5, 0.5]]]])
        >>> target = torch.tensor([[[[1.0, 0.0, 0.9]]]])
        >>> densification_loss(prediction, target, torch.tensor([[[[1.0, 1.0, 0.0]]]]))
        tensor(0.5000)
    """
    return masked_l1_loss(prediction, target, mask, reduction)


class DensificationLoss(nn.Module):
    """Module form of :func:`densification_loss` (IID-LI densification).

    Call as ``loss(prediction, target, mask)`` with ``mask`` the held-out points.

    Args:
        reduction: ``"mean"`` (default) | ``"sum"`` | ``"none"``.

    Example:
        >>> import torch
        >>> x = torch.rand(2, 1, 4, 4)
        >>> DensificationLoss()(x, torch.zeros_like(x), torch.zeros(2, 1, 4, 4))
        tensor(0.)
    """

    def __init__(self, reduction: Reduction = "mean") -> None:
        super().__init__()
        check_reduction(reduction)
        self.reduction = reduction

    def forward(self, prediction: Tensor, target: Tensor, mask: Tensor) -> Tensor:
        return densification_loss(prediction, target, mask, self.reduction)

    def extra_repr(self) -> str:
        return f"reduction={self.reduction!r}"
