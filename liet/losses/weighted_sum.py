"""Weighted sum of named loss terms, with lazy evaluation and a log of each term.

A training objective states its weights once and hands over its terms by name each step::

    objective = WeightedSum({"img": 100.0, "phy": 10.0, "aa": 0.0})
    total, logs = objective({
        "img": lambda: img_loss(x_ii, x_i),
        "phy": lambda: phy_loss(x_i, x_ri, x_si),
        "aa": lambda: aa_loss(x_ri, x_rl, mask),   # weight 0: never called
    })
    total.backward()

Terms are zero-argument callables (thunks), called only when their weight is non-zero, so
an ablation (weight 0) costs nothing; an already computed tensor is accepted too. ``logs``
maps each evaluated term's name to its detached, unweighted value.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping

import torch
from torch import Tensor, nn

__all__ = ["WeightedSum", "weighted_sum"]

Term = Callable[[], Tensor] | Tensor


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
    weights: Mapping[str, float], terms: Mapping[str, Term]
) -> tuple[Tensor, dict[str, Tensor]]:
    """Compute ``sum_name weights[name] * terms[name]`` and the per-term values.

    Args:
        weights: term name -> weight (finite number).
        terms: term name -> zero-argument callable returning a scalar tensor, or the scalar
            tensor itself. Every name must have a weight; a term with a non-zero weight must
            be present; a term with weight 0 may be omitted and is never called.

    Returns:
        ``(total, logs)``: the weighted sum (a scalar tensor; ``tensor(0.)`` if every weight
        is 0), and ``{name: value.detach()}`` of the unweighted value of each evaluated term,
        in the order of ``weights``.

    Raises:
        ValueError: naming terms without a weight, missing terms with non-zero weights, or
            terms that are not scalars.
        TypeError: on a term that is neither a tensor nor a callable returning one.

    Example:
        >>> import torch
        >>> def never():
        ...     raise AssertionError("not called")
        >>> total, logs = weighted_sum(
        ...     {"img": 100.0, "phy": 10.0, "aa": 0.0},
        ...     {"img": lambda: torch.tensor(0.5), "phy": torch.tensor(2.0), "aa": never},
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
        term = terms[name]
        value = term if isinstance(term, Tensor) else term() if callable(term) else term
        if not isinstance(value, Tensor):
            raise TypeError(
                f"term {name!r} must be a tensor or a callable returning one, "
                f"got {type(value).__name__}"
            )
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

    ``total, logs = objective(terms)`` with ``terms`` a mapping name -> thunk (or tensor).

    Args:
        weights: term name -> weight. A weight of 0 switches a term off: its thunk is never
            called and it may be left out of ``terms``.

    Example:
        >>> import torch
        >>> objective = WeightedSum({"img": 100, "phy": 10})
        >>> total, logs = objective(
        ...     {"img": lambda: torch.tensor(0.01), "phy": lambda: torch.tensor(0.1)}
        ... )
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

    def forward(self, terms: Mapping[str, Term]) -> tuple[Tensor, dict[str, Tensor]]:
        return weighted_sum(self._weights, terms)

    def extra_repr(self) -> str:
        return ", ".join(f"{name}={weight:g}" for name, weight in self._weights.items())
