"""Densification loss of IID-LI's LiDAR intensity densification module.

The densification network is trained self-supervised: part of the observed LiDAR points is
hidden from its input and it is scored on those held-out points only, so the task is not
the identity (docs/reference.md sec. 7): ``mean over held-out points of |prediction - target|``.
"""

from __future__ import annotations

from torch import Tensor, nn

from liet.losses._utils import (
    Reduction,
    check_batch_spatial,
    check_mask,
    check_reduction,
    check_same_shape,
    check_shape,
    format_shape,
    masked_reduce,
)

__all__ = ["DensificationLoss", "densification_loss"]


def densification_loss(
    prediction: Tensor, target: Tensor, mask: Tensor, reduction: Reduction = "mean"
) -> Tensor:
    r"""Masked L1 between densified and observed LiDAR intensity on held-out points.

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
    check_reduction(reduction)
    check_shape(prediction, "prediction", ("B", "C", "H", "W"))
    check_shape(target, "target", ("B", "C", "H", "W"))
    check_same_shape(prediction, target, "prediction", "target")
    mask = check_mask(mask, "mask", prediction, ("B", "C", "H", "W"))
    check_batch_spatial(prediction, mask, "prediction", "mask")
    if mask.shape[1] not in (1, prediction.shape[1]):
        raise ValueError(
            f"mask must have 1 or {prediction.shape[1]} channels like prediction "
            f"{format_shape(prediction.shape)}, got {format_shape(mask.shape)}"
        )
    return masked_reduce((prediction - target).abs(), mask, reduction)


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
