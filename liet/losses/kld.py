"""KLD loss ``L_KLD`` (LIET eq. 6) between softmaxed style codes.

Eq. 6 compares log-probabilities of the style codes, ``q(p) = softmax(p)`` over the style
channels: ``|| log q(p_RI) - log q(p_R) || + || log q(p_SI) - log q(p_S) ||``. It is computed
with ``log_softmax``, so it is finite for any finite input (the reference's call is NaN on
current PyTorch). Softmax ignores a constant added to all channels, so codes that differ by
a per-sample constant give 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

from torch import Tensor, nn

from liet.losses._utils import (
    Reduction,
    check_choice,
    check_reduction,
    check_same_shape,
    check_shape,
    reduce,
    split_pairs,
    sum_terms,
)

__all__ = ["KLDLoss", "kld_loss"]

KLDMode = Literal["l1_log", "kl"]
_MODES = ("l1_log", "kl")

Pairs = Sequence[tuple[Tensor, Tensor]]


def _kld_pair(pred: Tensor, ref: Tensor, mode: str, reduction: str, suffix: str) -> Tensor:
    check_shape(pred, f"style_pred{suffix}", ("B", "C", 1, 1), ("B", "C"))
    check_shape(ref, f"style_ref{suffix}", ("B", "C", 1, 1), ("B", "C"))
    check_same_shape(pred, ref, f"style_pred{suffix}", f"style_ref{suffix}")
    if pred.shape[1] < 2:
        raise ValueError(
            f"style_pred{suffix} needs at least 2 style channels (softmax over one channel "
            f"is constant), got shape {tuple(pred.shape)}"
        )
    log_q_pred = pred.log_softmax(dim=1)
    log_q_ref = ref.log_softmax(dim=1)
    if mode == "l1_log":
        return reduce((log_q_pred - log_q_ref).abs(), reduction)
    # KL(q_ref || q_pred) per sample, summed over the style channels: (B,)
    per_sample = (log_q_ref.exp() * (log_q_ref - log_q_pred)).flatten(1).sum(dim=1)
    return reduce(per_sample, reduction)


def kld_loss(
    style_pred: Tensor | Pairs,
    style_ref: Tensor | None = None,
    mode: KLDMode = "l1_log",
    reduction: Reduction = "mean",
) -> Tensor:
    r"""KLD loss ``L_KLD`` (LIET eq. 6) between the softmax distributions of style codes.

    ``mode="l1_log"`` (default, eq. 6 as written):
    ``mean |log_softmax(p_pred) - log_softmax(p_ref)|`` over batch and style channels.
    ``mode="kl"``: the true divergence ``KL(q_ref || q_pred) = sum_c q_ref (log q_ref -
    log q_pred)`` per sample, averaged over the batch.

    Args:
        style_pred: predicted style code ``(B, C, 1, 1)`` or ``(B, C)`` with ``C >= 2``
            (e.g. ``p_RI``), or a sequence of ``(style_pred, style_ref)`` pairs whose losses
            are summed (eq. 6 has two).
        style_ref: reference style code of the same shape (e.g. the prior sample ``p_R``).
        mode: ``"l1_log"`` | ``"kl"``.
        reduction: ``"mean"`` | ``"sum"`` | ``"none"``. For ``"l1_log"``, ``"none"`` returns
            the element-wise values (shape of the codes); for ``"kl"`` the per-sample
            divergences ``(B,)``, which ``"mean"`` averages and ``"sum"`` adds up.

    Returns:
        A scalar, or the unreduced values for ``reduction="none"``.

    Raises:
        ValueError: on mismatched or non-code shapes, or fewer than 2 style channels.

    Example:
        >>> import torch
        >>> p = torch.tensor([[1.0, 2.0, 3.0]])
        >>> kld_loss(p, p + 5.0)
        tensor(0.)
        >>> kld_loss(torch.tensor([[0.0, 0.0]]), torch.tensor([[0.0, 2.0]])).round(decimals=4)
        tensor(1.)
    """
    check_choice(mode, "mode", _MODES)
    check_reduction(reduction)
    pairs = split_pairs(style_pred, style_ref, "kld_loss")
    single = isinstance(style_pred, Tensor)
    terms = [
        _kld_pair(p, r, mode, reduction, "" if single else f"[{i}]")
        for i, (p, r) in enumerate(pairs)
    ]
    return sum_terms(terms, reduction, "kld_loss")


class KLDLoss(nn.Module):
    """Module form of :func:`kld_loss` (``L_KLD``, LIET eq. 6).

    Call as ``loss(style_pred, style_ref)`` or ``loss([(p_RI, p_R), (p_SI, p_S)])``.

    Args:
        mode: ``"l1_log"`` (default) | ``"kl"``.
        reduction: ``"mean"`` (default) | ``"sum"`` | ``"none"``.

    Example:
        >>> import torch
        >>> loss = KLDLoss()
        >>> p = torch.randn(2, 8, 1, 1)
        >>> loss(p, p - 3.0).abs() < 1e-6
        tensor(True)
    """

    def __init__(self, mode: KLDMode = "l1_log", reduction: Reduction = "mean") -> None:
        super().__init__()
        check_choice(mode, "mode", _MODES)
        check_reduction(reduction)
        self.mode = mode
        self.reduction = reduction

    def forward(self, style_pred: Tensor | Pairs, style_ref: Tensor | None = None) -> Tensor:
        return kld_loss(style_pred, style_ref, self.mode, self.reduction)

    def extra_repr(self) -> str:
        return f"mode={self.mode!r}, reduction={self.reduction!r}"
