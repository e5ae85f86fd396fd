"""Weighted sum of named loss terms, with a log of each term's unweighted value.

A training objective states its weights once and, each step, computes the terms that
are active (non-zero weight) and hands them over by name::

    objective = WeightedSum({"img": 100.0, "phy": 10.0, "aa": 0.0})
    terms = {"img": img_loss(x_ii, x_i), "phy": phy_loss(x_i, x_ri, x_si)}
    if objective.active("aa"):             # weight 0: not computed at all
        terms["aa"] = aa_loss(x_ri, x_rl, mask)
    total, logs = objective(terms)
    total.backward()

:meth:`WeightedSum.active` is the one switch: an ablation (weight 0) costs nothing because
its term is never computed, and a term whose weight is 0 may be left out of ``terms``.
``logs`` maps each summed term's name to its detached, unweighted value.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping

import torch
from torch import Tensor, nn

__all__ = ["WeightedSum", "weighted_sum"]


def _check_weights(weights: Mapping[str, float]) -> dict[str, float]:
    if not isinstance(weights, Mapping):
        raise TypeError(f"weights must be a mapping name -> weight, got {type(weights).__name__}")
    checked: dict[str, float] = {}
    for name, weight in weights.items():
        if not isinstance(name, str) or not name:
            raise TypeError(f"term names must be non-empty strings, got {name!r}")
        if isinstance(weight, bool) or not isinstance(weight, numbers.Real):
            raise TypeError(f"weight of {name!r} must be a number, got {type(weight).__name__}")
        if not math.isfinite(weight):
            raise ValueError(f"weight of {name!r} must be finite, got {weight}")
        checked[name] = float(weight)
    return checked


def weighted_sum(
    weights: Mapping[str, float], terms: Mapping[str, Tensor]
) -> tuple[Tensor, dict[str, Tensor]]:
    """Compute ``sum_name weights[name] * terms[name]`` and the per-term values.

    Args:
        weights: term name -> weight (finite number).
        terms: term name -> scalar tensor. Every name must have a weight; a term with a
            non-zero weight must be present; a term with weight 0 may be omitted (compute
            only the active ones) and is ignored if given.

    Returns:
        ``(total, logs)``: the weighted sum (a scalar tensor; ``tensor(0.)`` if every weight
        is 0), and ``{name: value.detach()}`` of the unweighted value of each summed term,
        in the order of ``weights``.

    Raises:
        ValueError: naming terms without a weight, missing terms with non-zero weights, or
            terms that are not scalars.
        TypeError: on a term that is not a tensor.

    Example:
        >>> import torch
        >>> total, logs = weighted_sum(
        ...     {"img": 100.0, "phy": 10.0, "aa": 0.0},
        ...     {"img": torch.tensor(0.5), "phy": torch.tensor(2.0)},
        ... )
        >>> total, logs
        (tensor(70.), {'img': tensor(0.5000), 'phy': tensor(2.)})
    """
    weights = _check_weights(weights)
    if not isinstance(terms, Mapping):
        raise TypeError(f"terms must be a mapping name -> term, got {type(terms).__name__}")
    unknown = [name for name in terms if name not in weights]
    if unknown:
        raise ValueError(f"terms without a weight: {unknown}; weighted terms: {list(weights)}")
    missing = [name for name, w in weights.items() if w != 0.0 and name not in terms]
    if missing:
        raise ValueError(f"missing terms with non-zero weight: {missing}")

    total: Tensor | None = None
    logs: dict[str, Tensor] = {}
    for name, weight in weights.items():
        if weight == 0.0 or name not in terms:
            continue
        value = terms[name]
        if not isinstance(value, Tensor):
            hint = (" (compute the term itself, and skip it where WeightedSum.active(name) is "
                    "False)" if callable(value) else "")
            raise TypeError(f"term {name!r} must be a tensor, got {type(value).__name__}{hint}")
        if value.numel() != 1:
            raise ValueError(
                f"term {name!r} must be a scalar, got shape {tuple(value.shape)} "
                "(reduce it, e.g. reduction='mean')"
            )
        value = value.reshape(())
        logs[name] = value.detach()
        total = weight * value if total is None else total + weight * value
    if total is None:
        total = torch.zeros(())
    return total, logs


class WeightedSum(nn.Module):
    """Module form of :func:`weighted_sum`: stores the weights, call with the terms.

    ``total, logs = objective(terms)`` with ``terms`` a mapping name -> scalar tensor.

    Args:
        weights: term name -> weight. A weight of 0 switches a term off: :meth:`active` is
            ``False`` for it, so it is not computed, and it may be left out of ``terms``.

    Example:
        >>> import torch
        >>> objective = WeightedSum({"img": 100, "phy": 10, "aa": 0})
        >>> objective.active("phy"), objective.active("aa")
        (True, False)
        >>> total, logs = objective({"img": torch.tensor(0.01), "phy": torch.tensor(0.1)})
        >>> round(total.item(), 4), sorted(logs)
        (2.0, ['img', 'phy'])
    """

    def __init__(self, weights: Mapping[str, float]) -> None:
        super().__init__()
        self._weights = _check_weights(weights)

    @property
    def weights(self) -> dict[str, float]:
        """A copy of the term weights, name -> weight."""
        return dict(self._weights)

    def active(self, name: str) -> bool:
        """Whether term ``name`` has a non-zero weight (and so must be computed and given)."""
        return self._weights.get(name, 0.0) != 0.0

    @property
    def active_terms(self) -> tuple[str, ...]:
        """The names of the terms with a non-zero weight, in order."""
        return tuple(n for n, w in self._weights.items() if w != 0.0)

    def forward(self, terms: Mapping[str, Tensor]) -> tuple[Tensor, dict[str, Tensor]]:
        return weighted_sum(self._weights, terms)

    def extra_repr(self) -> str:
        return ", ".join(f"{name}={weight:g}" for name, weight in self._weights.items())
