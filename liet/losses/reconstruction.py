"""Reconstruction losses of LIET (eqs. 1-3): mean absolute error between pairs.

``L_img`` (eq. 1) compares within-domain reconstructions with their inputs, ``L_sty``
(eq. 2) re-encoded style codes with the codes that generated them, and ``L_cnt`` (eq. 3)
re-encoded content codes with the content they came from. Each equation is a sum of
norms; every loss here takes either one ``(prediction, target)`` pair or a sequence of
pairs and returns the sum of their mean absolute errors.

:func:`masked_l1_loss` is the same mean absolute error taken over the pixels a mask
selects: the reconstruction error of a sparse map (a LiDAR scan is defined only at its
returns).
"""

from __future__ import annotations

from collections.abc import Sequence

from torch import Tensor, nn

from liet.losses._utils import (
    Dim,
    Reduction,
    check_batch_spatial,
    check_mask,
    check_reduction,
    check_same_shape,
    check_shape,
    format_shape,
    masked_reduce,
    reduce,
    split_pairs,
    sum_terms,
)

__all__ = [
    "ContentReconstructionLoss",
    "ImageReconstructionLoss",
    "MaskedL1Loss",
    "StyleReconstructionLoss",
    "content_reconstruction_loss",
    "image_reconstruction_loss",
    "masked_l1_loss",
    "style_reconstruction_loss",
]

Pairs = Sequence[tuple[Tensor, Tensor]]

_MAP: tuple[tuple[Dim, ...], ...] = (("B", "C", "H", "W"),)
_CODE: tuple[tuple[Dim, ...], ...] = (("B", "C", 1, 1), ("B", "C"))


def _mae(
    prediction: Tensor | Pairs,
    target: Tensor | None,
    reduction: str,
    patterns: tuple[tuple[Dim, ...], ...],
    loss_name: str,
) -> Tensor:
    check_reduction(reduction)
    terms = []
    for i, (p, t) in enumerate(split_pairs(prediction, target, loss_name)):
        suffix = "" if isinstance(prediction, Tensor) else f"[{i}]"
        check_shape(p, f"prediction{suffix}", *patterns)
        check_shape(t, f"target{suffix}", *patterns)
        check_same_shape(p, t, f"prediction{suffix}", f"target{suffix}")
        terms.append(reduce((p - t).abs(), reduction))
    return sum_terms(terms, reduction, loss_name)


def image_reconstruction_loss(
    prediction: Tensor | Pairs, target: Tensor | None = None, reduction: Reduction = "mean"
) -> Tensor:
    r"""Image reconstruction loss ``L_img`` (LIET eq. 1): mean absolute error.

    .. math:: \mathcal{L}^{img} = \sum_k \operatorname{mean} |x^{(k)}_{pred} - x^{(k)}|

    Args:
        prediction: reconstruction ``(B, C, H, W)``, or a sequence of
            ``(prediction, target)`` pairs (then ``target`` is omitted); pairs may differ in
            shape (e.g. a 3-channel image and a 1-channel LiDAR map).
        target: the input that was reconstructed, same shape as ``prediction``. Any value
            range; liet compares values in ``[0, 1]``.
        reduction: ``"mean"`` (default) averages each pair's absolute differences, ``"sum"``
            sums them; both then add up the pairs. ``"none"`` returns the element-wise sum
            over pairs, which must then share one shape.

    Returns:
        A scalar, or the element-wise map for ``reduction="none"``.

    Raises:
        ValueError: if a pair's shapes differ or are not 4-D, or the sequence is empty.

    Example:
        >>> import torch
        >>> pred = torch.tensor([[[[0.0, 0.5]]]])
        >>> image_reconstruction_loss(pred, torch.ones(1, 1, 1, 2))
        tensor(0.7500)
        >>> image_reconstruction_loss([(pred, torch.ones(1, 1, 1, 2)), (pred, pred)])
        tensor(0.7500)
    """
    return _mae(prediction, target, reduction, _MAP, "image_reconstruction_loss")


def style_reconstruction_loss(
    prediction: Tensor | Pairs, target: Tensor | None = None, reduction: Reduction = "mean"
) -> Tensor:
    r"""Style reconstruction loss ``L_sty`` (LIET eq. 2): mean absolute error of style codes.

    Args:
        prediction: re-encoded style code ``(B, C, 1, 1)`` or ``(B, C)``, or a sequence of
            ``(prediction, target)`` pairs (then ``target`` is omitted).
        target: the style code the prediction was generated from, same shape.
        reduction: ``"mean"`` | ``"sum"`` | ``"none"``, as in
            :func:`image_reconstruction_loss`.

    Returns:
        A scalar, or the element-wise values for ``reduction="none"``.

    Raises:
        ValueError: if a pair's shapes differ or are not ``(B, C, 1, 1)`` / ``(B, C)``.

    Example:
        >>> import torch
        >>> style_reconstruction_loss(torch.zeros(2, 4, 1, 1), torch.full((2, 4, 1, 1), 2.0))
        tensor(2.)
    """
    return _mae(prediction, target, reduction, _CODE, "style_reconstruction_loss")


def content_reconstruction_loss(
    prediction: Tensor | Pairs, target: Tensor | None = None, reduction: Reduction = "mean"
) -> Tensor:
    r"""Content reconstruction loss ``L_cnt`` (LIET eq. 3): mean absolute error of content codes.

    Args:
        prediction: re-encoded content code ``(B, C, h, w)``, or a sequence of
            ``(prediction, target)`` pairs (then ``target`` is omitted).
        target: the content code the prediction was generated from, same shape.
        reduction: ``"mean"`` | ``"sum"`` | ``"none"``, as in
            :func:`image_reconstruction_loss`.

    Returns:
        A scalar, or the element-wise values for ``reduction="none"``.

    Raises:
        ValueError: if a pair's shapes differ or are not 4-D.

    Example:
        >>> import torch
        >>> c = torch.zeros(1, 2, 2, 2)
        >>> content_reconstruction_loss([(c + 1, c), (c - 3, c)])
        tensor(4.)
    """
    return _mae(prediction, target, reduction, _MAP, "content_reconstruction_loss")


def masked_l1_loss(
    prediction: Tensor, target: Tensor, mask: Tensor, reduction: Reduction = "mean"
) -> Tensor:
    r"""Mean absolute error over the pixels where ``mask`` is set.

    .. math:: \frac{\sum m \, |x_{pred} - x|}{\sum m}

    The reconstruction error of a sparse map, e.g. a LiDAR intensity map whose missing
    pixels hold no measurement (LIET's L-domain term of eq. 1 on the observed points).

    Args:
        prediction: ``(B, C, H, W)``, any value range (liet compares [0, 1] values).
        target: same shape; values off the mask are ignored.
        mask: ``(B, 1, H, W)`` or ``(B, C, H, W)`` in ``{0, 1}`` (bool accepted), or soft
            weights in ``[0, 1]``.
        reduction: ``"mean"`` (default; over the masked elements of the whole batch) |
            ``"sum"`` | ``"none"`` (the distance map, zero off the mask).

    Returns:
        A scalar, or the distance map for ``reduction="none"``; 0 with a zero gradient when
        the mask is empty.

    Raises:
        ValueError: on non-4-D inputs, a ``prediction`` / ``target`` shape mismatch, or a mask
            that does not fit them.

    Example:
        >>> import torch
        >>> prediction = torch.tensor([[[[0.5, 0.5, 0.5]]]])
        >>> target = torch.tensor([[[[1.0, 0.0, 0.9]]]])
        >>> masked_l1_loss(prediction, target, torch.tensor([[[[1.0, 1.0, 0.0]]]]))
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


class _ReconstructionLoss(nn.Module):
    def __init__(self, reduction: Reduction = "mean") -> None:
        super().__init__()
        check_reduction(reduction)
        self.reduction = reduction

    def extra_repr(self) -> str:
        return f"reduction={self.reduction!r}"


class ImageReconstructionLoss(_ReconstructionLoss):
    """Module form of :func:`image_reconstruction_loss` (``L_img``, eq. 1).

    Call as ``loss(prediction, target)`` or ``loss([(p1, t1), (p2, t2), ...])``.

    Args:
        reduction: ``"mean"`` (default) | ``"sum"`` | ``"none"``.

    Example:
        >>> import torch
        >>> loss = ImageReconstructionLoss()
        >>> loss(torch.zeros(1, 3, 4, 4), torch.ones(1, 3, 4, 4))
        tensor(1.)
    """

    def forward(self, prediction: Tensor | Pairs, target: Tensor | None = None) -> Tensor:
        return image_reconstruction_loss(prediction, target, self.reduction)


class StyleReconstructionLoss(_ReconstructionLoss):
    """Module form of :func:`style_reconstruction_loss` (``L_sty``, eq. 2).

    Call as ``loss(prediction, target)`` or ``loss([(p1, t1), (p2, t2), ...])``.

    Args:
        reduction: ``"mean"`` (default) | ``"sum"`` | ``"none"``.

    Example:
        >>> import torch
        >>> loss = StyleReconstructionLoss()
        >>> loss([(torch.zeros(1, 8), torch.ones(1, 8)), (torch.ones(1, 8), torch.ones(1, 8))])
        tensor(1.)
    """

    def forward(self, prediction: Tensor | Pairs, target: Tensor | None = None) -> Tensor:
        return style_reconstruction_loss(prediction, target, self.reduction)


class ContentReconstructionLoss(_ReconstructionLoss):
    """Module form of :func:`content_reconstruction_loss` (``L_cnt``, eq. 3).

    Call as ``loss(prediction, target)`` or ``loss([(p1, t1), (p2, t2), ...])``.

    Args:
        reduction: ``"mean"`` (default) | ``"sum"`` | ``"none"``.

    Example:
        >>> import torch
        >>> loss = ContentReconstructionLoss(reduction="sum")
        >>> loss(torch.zeros(1, 2, 2, 2), torch.ones(1, 2, 2, 2))
        tensor(8.)
    """

    def forward(self, prediction: Tensor | Pairs, target: Tensor | None = None) -> Tensor:
        return content_reconstruction_loss(prediction, target, self.reduction)


class MaskedL1Loss(_ReconstructionLoss):
    """Module form of :func:`masked_l1_loss`: mean absolute error on the masked pixels.

    Call as ``loss(prediction, target, mask)``.

    Args:
        reduction: ``"mean"`` (default) | ``"sum"`` | ``"none"``.

    Example:
        >>> import torch
        >>> x, mask = torch.zeros(1, 1, 2, 2), torch.tensor([[[[1.0, 0.0], [0.0, 0.0]]]])
        >>> MaskedL1Loss()(x, torch.full_like(x, 0.5), mask)
        tensor(0.5000)
    """

    def forward(self, prediction: Tensor, target: Tensor, mask: Tensor) -> Tensor:
        return masked_l1_loss(prediction, target, mask, self.reduction)
