"""Private helpers shared by the losses: input checks, reductions and masked statistics.

Nothing here is public API; import the losses from :mod:`liet.losses` or
:mod:`liet.losses.functional` instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import torch
from torch import Tensor

Reduction = Literal["mean", "sum", "none"]
"""How a loss reduces its per-element values: ``"mean"``, ``"sum"`` or ``"none"``."""

REDUCTIONS: tuple[str, ...] = ("mean", "sum", "none")

Dim = int | str
"""One entry of a shape pattern: an exact size (``3``) or a named free size (``"B"``)."""


def format_shape(shape: Sequence[int]) -> str:
    """Format a shape as ``(2, 3, 8, 8)``."""
    return "(" + ", ".join(str(int(s)) for s in shape) + ")"


def _format_pattern(pattern: Sequence[Dim]) -> str:
    return "(" + ", ".join(str(p) for p in pattern) + ")"


def check_tensor(x: object, name: str) -> Tensor:
    """Raise ``TypeError`` unless ``x`` is a tensor; return it."""
    if not isinstance(x, Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    return x


def check_floating(x: Tensor, name: str) -> None:
    """Raise ``TypeError`` unless ``x`` has a floating-point dtype."""
    if not x.is_floating_point():
        raise TypeError(f"{name} must be a floating-point tensor, got dtype {x.dtype}")


def check_shape(x: object, name: str, *patterns: Sequence[Dim]) -> Tensor:
    """Check that ``x`` is a tensor matching one of ``patterns``; return it.

    A pattern is a sequence of exact sizes (ints) and free, named sizes (strings), e.g.
    ``("B", 3, "H", "W")``. Named sizes are not tied across tensors here; use
    :func:`check_same_shape` or :func:`check_batch_spatial` for that.

    Raises:
        TypeError: if ``x`` is not a floating-point tensor.
        ValueError: naming ``name``, the accepted patterns and the actual shape.
    """
    x = check_tensor(x, name)
    check_floating(x, name)
    for pattern in patterns:
        if x.dim() == len(pattern) and all(
            isinstance(p, str) or int(s) == p for s, p in zip(x.shape, pattern)
        ):
            return x
    accepted = " or ".join(_format_pattern(p) for p in patterns)
    raise ValueError(f"{name} must have shape {accepted}, got {format_shape(x.shape)}")


def check_same_shape(a: Tensor, b: Tensor, name_a: str, name_b: str) -> None:
    """Raise ``ValueError`` naming both shapes unless ``a`` and ``b`` have the same shape."""
    if a.shape != b.shape:
        raise ValueError(
            f"{name_a} and {name_b} must have the same shape, got "
            f"{format_shape(a.shape)} and {format_shape(b.shape)}"
        )


def check_batch_spatial(ref: Tensor, other: Tensor, name_ref: str, name_other: str) -> None:
    """Raise ``ValueError`` unless two ``(B, C, H, W)`` tensors agree in ``B``, ``H`` and ``W``."""
    if (ref.shape[0], *ref.shape[2:]) != (other.shape[0], *other.shape[2:]):
        raise ValueError(
            f"{name_ref} and {name_other} must agree in batch size and spatial size (B, H, W), "
            f"got {format_shape(ref.shape)} and {format_shape(other.shape)}"
        )


def check_reduction(reduction: str) -> None:
    """Raise ``ValueError`` unless ``reduction`` is ``"mean"``, ``"sum"`` or ``"none"``."""
    if reduction not in REDUCTIONS:
        raise ValueError(f"reduction must be one of {REDUCTIONS}, got {reduction!r}")


def check_choice(value: str, name: str, choices: Sequence[str]) -> None:
    """Raise ``ValueError`` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {tuple(choices)}, got {value!r}")


def reduce(x: Tensor, reduction: str) -> Tensor:
    """Reduce element-wise loss values ``x`` by ``reduction`` (already checked)."""
    if reduction == "mean":
        return x.mean()
    if reduction == "sum":
        return x.sum()
    return x


def masked_reduce(values: Tensor, mask: Tensor, reduction: str) -> Tensor:
    """Reduce ``values * mask`` over the masked elements.

    ``values`` is ``(B, C, H, W)`` and ``mask`` ``(B, 1, H, W)`` or ``(B, C, H, W)`` with
    values in ``[0, 1]``. ``"mean"`` is the sum of ``values * mask`` divided by the number of
    masked elements (``mask`` broadcast to ``values``), pooled over the batch; it is 0 with a
    zero gradient when the mask is empty. ``"sum"`` sums ``values * mask``; ``"none"`` returns
    ``values * mask``.
    """
    weighted = values * mask
    if reduction == "none":
        return weighted
    total = weighted.sum()
    if reduction == "sum":
        return total
    count = mask.expand_as(values).sum()
    # clamp: an empty mask gives 0 / 1 = 0 (the numerator is exactly 0), never 0 / 0.
    return total / count.clamp_min(1.0)


def decode_gamma(x: Tensor, gamma: float) -> Tensor:
    """``x ** gamma`` (clamped to >= 1e-6 first, so the gradient stays finite at 0): a
    gamma-encoded map in [0, 1] decoded to linear light; ``x`` itself for gamma 1."""
    return x if gamma == 1.0 else x.clamp_min(1e-6) ** gamma


def instance_normalize(x: Tensor, eps: float, mask: Tensor | None = None) -> Tensor:
    """Normalise each sample and channel of ``x`` ``(B, C, H, W)`` to zero mean, unit variance.

    Statistics are taken over ``H, W`` (all pixels, or the pixels where ``mask`` ``(B, 1, H, W)``
    is set, weighted by it). The variance is biased (as in instance normalisation) and ``eps``
    is added inside the square root, so a constant map (or an empty mask) maps to 0 and keeps
    a finite gradient.
    """
    if mask is None:
        mean = x.mean(dim=(2, 3), keepdim=True)
        var = (x - mean).square().mean(dim=(2, 3), keepdim=True)
    else:
        count = mask.sum(dim=(2, 3), keepdim=True).clamp_min(1.0)
        mean = (x * mask).sum(dim=(2, 3), keepdim=True) / count
        var = ((x - mean).square() * mask).sum(dim=(2, 3), keepdim=True) / count
    return (x - mean) / torch.sqrt(var + eps)


def split_pairs(
    prediction: Tensor | Sequence[tuple[Tensor, Tensor]],
    target: Tensor | None,
    loss_name: str,
) -> list[tuple[Tensor, Tensor]]:
    """Turn the two call forms ``(prediction, target)`` and ``([(p1, t1), ...])`` into pairs.

    Raises:
        TypeError: on a tensor without a target, a sequence with a target, or a malformed pair.
        ValueError: on an empty sequence.
    """
    if isinstance(prediction, Tensor):
        if target is None:
            raise TypeError(f"{loss_name}: a prediction tensor needs a target tensor")
        return [(prediction, target)]
    if target is not None:
        raise TypeError(
            f"{loss_name}: pass either (prediction, target) tensors or one sequence of "
            "(prediction, target) pairs, not a sequence and a target"
        )
    if not isinstance(prediction, Sequence) or isinstance(prediction, (str, bytes)):
        raise TypeError(
            f"{loss_name}: expected a tensor or a sequence of (prediction, target) pairs, "
            f"got {type(prediction).__name__}"
        )
    pairs = list(prediction)
    if not pairs:
        raise ValueError(f"{loss_name}: the sequence of (prediction, target) pairs is empty")
    for i, pair in enumerate(pairs):
        if not isinstance(pair, (tuple, list)) or len(pair) != 2:
            raise TypeError(f"{loss_name}: item {i} must be a (prediction, target) pair")
    return [(p, t) for p, t in pairs]


def sum_terms(terms: Sequence[Tensor], reduction: str, loss_name: str) -> Tensor:
    """Sum per-pair loss values; with ``reduction="none"`` they must share one shape."""
    if reduction == "none":
        shapes = {tuple(t.shape) for t in terms}
        if len(shapes) > 1:
            listed = ", ".join(format_shape(s) for s in (tuple(t.shape) for t in terms))
            raise ValueError(
                f"{loss_name}: reduction='none' over several pairs needs pairs of one shape, "
                f"got {listed}"
            )
    total = terms[0]
    for term in terms[1:]:
        total = total + term
    return total


def check_mask(mask: object, name: str, like: Tensor, *patterns: Sequence[Dim]) -> Tensor:
    """Check a mask's shape and return it as a tensor of ``like``'s dtype.

    Boolean and integer masks are converted; floating masks keep their values (``{0, 1}``
    intended; values in between act as weights).
    """
    mask = check_tensor(mask, name)
    if not mask.is_floating_point():
        mask = mask.to(like.dtype)
    check_shape(mask, name, *patterns)
    return mask


#: An albedo compared with a LiDAR-path albedo: RGB or gray.
ALBEDO_PATTERNS = (("B", 3, "H", "W"), ("B", 1, "H", "W"))


def check_albedo_pair(albedo_from_image: object, albedo_from_lidar: object, mask: object) -> Tensor:
    """Check the inputs of an albedo alignment (L_AA) and return the mask as a tensor.

    ``albedo_from_image`` and ``albedo_from_lidar``: the same shape, ``(B, 3, H, W)`` or
    ``(B, 1, H, W)``; ``mask``: ``(B, 1, H, W)`` over the same batch and pixels.
    """
    check_shape(albedo_from_image, "albedo_from_image", *ALBEDO_PATTERNS)
    check_shape(albedo_from_lidar, "albedo_from_lidar", *ALBEDO_PATTERNS)
    check_same_shape(albedo_from_image, albedo_from_lidar, "albedo_from_image", "albedo_from_lidar")
    mask = check_mask(mask, "mask", albedo_from_image, ("B", 1, "H", "W"))
    check_batch_spatial(albedo_from_image, mask, "albedo_from_image", "mask")
    return mask
