"""The interface of a training objective and what all three methods share.

An objective turns a batch into the two losses of a GAN iteration:

- :meth:`Objective.discriminator_loss`: the generator's outputs are made under
  ``torch.no_grad()`` (no graph is built for them) and scored by the discriminators
  against real samples;
- :meth:`Objective.generator_loss`: every term of the method's objective, with each
  encoding computed once and reused by all terms that need it.

Both return ``(total, {term name: float})``: the weighted sum that is optimised and the
*unweighted* value of every active term. Terms are composed with
:class:`liet.losses.WeightedSum`, whose ``active(term)`` is the one switch: a term whose
weight is 0 is not computed at all (``if self.active("aa"): ...``) and not reported.

Objectives drive an :class:`liet.models.IntrinsicModel` through its training interface
(``encode``, ``map_style``, ``decode``, ``discriminate``, ``to_network``,
``from_network``, ``prepare_image``, ...; see docs/dev/CONTRACTS.md).

Value ranges (docs/dev/CONTRACTS.md): images and domain samples go through
``model.to_network`` (or ``model.prepare_image``) before encoding; reconstruction terms
compare ``model.from_network(output)`` with the [0, 1] input, so their weights keep the
scale of the reference (whose L1 is measured in units of the [0, 1] range); the
physical, albedo-alignment, VGG, smoothness and intensity terms take [0, 1] values.

Batches are dicts on the training device (see :mod:`liet.train.data`): ``image``
(B, 3, H, W), ``lidar`` and ``mask`` (B, 1, H, W), ``domain_albedo`` and ``domain_shade``
(B, 3, H, W), all in [0, 1].
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import torch
from torch import Tensor, nn

from liet.losses import WeightedSum
from liet.losses.weighted_sum import weighted_sum
from liet.models import IntrinsicModel

__all__ = ["Objective", "Terms", "random_styles"]

Terms = dict[str, Tensor]


def random_styles(like: Tensor, mean: float) -> Tensor:
    """A style code drawn from N(``mean``, I), shaped like ``like`` (float32 on its device)."""
    return torch.randn(like.shape, device=like.device, dtype=torch.float32) + mean


class Objective(nn.Module):
    """Base class of the per-method objectives.

    Args:
        weights: term name -> weight; terms with weight 0 are skipped.

    Subclasses implement :meth:`discriminator_terms`, :meth:`generator_terms` and
    :meth:`visuals`, and list their possible terms in :attr:`GENERATOR_TERMS`.
    """

    GENERATOR_TERMS: ClassVar[tuple[str, ...]] = ()
    DISCRIMINATOR_TERMS: ClassVar[tuple[str, ...]] = ("adv",)

    def __init__(self, weights: Mapping[str, float]) -> None:
        super().__init__()
        unknown = set(weights) - set(self.GENERATOR_TERMS)
        if unknown:  # pragma: no cover - a programming error in a subclass
            raise ValueError(f"{type(self).__name__}: weights for unknown terms {sorted(unknown)}")
        self.weights = {k: float(v) for k, v in weights.items()}
        self._g_sum = WeightedSum(self.weights)
        #: The training step about to run (0-based); the trainer sets it before each
        #: iteration, so a term's weight may follow a schedule (:meth:`weight_factor`).
        self.step = 0
        # the discriminator's adversarial loss carries the generator's adversarial weight
        self._d_sum = WeightedSum({"adv": self.weights.get("adv", 1.0)})
        #: "d" / "g" -> {translation: its adversarial loss, detached} of the last step
        self._adv_parts: dict[str, dict[str, Tensor]] = {}
        #: The discriminator loss of one translation's pair when D cannot tell real from fake
        #: (``AdversarialLoss.undecided``); set by the discriminator step.
        self.undecided_d_adv: float | None = None

    def weight_factor(self, term: str, step: int) -> float:
        """The factor in [0, 1] a term's weight is multiplied by at ``step`` (a schedule).

        The default is 1 for every term; a subclass overrides it, e.g. to start a term late
        or ramp it up. A factor of 0 switches the term off at that step (not computed).
        """
        return 1.0

    def active(self, term: str) -> bool:
        """Whether ``term`` is computed at the current :attr:`step`: a non-zero weight
        (``WeightedSum.active``) and a non-zero schedule factor (:meth:`weight_factor`)."""
        return self._g_sum.active(term) and self.weight_factor(term, self.step) != 0.0

    @property
    def generator_term_names(self) -> tuple[str, ...]:
        """The terms :meth:`generator_loss` reports."""
        return tuple(t for t in self.GENERATOR_TERMS if self.active(t))

    # ----------------------------------------------------------------- to implement
    def discriminator_terms(self, model: IntrinsicModel, batch: dict[str, Any]) -> Terms:
        """Unweighted discriminator terms (fakes made under ``torch.no_grad``)."""
        raise NotImplementedError

    def generator_terms(self, model: IntrinsicModel, batch: dict[str, Any]) -> Terms:
        """Unweighted generator terms, one entry per active term."""
        raise NotImplementedError

    def visuals(self, model: IntrinsicModel, batch: dict[str, Any]) -> tuple[Terms, Terms]:
        """``(panels, masks)`` for the PNG grids: name -> (B, C, H, W) in [0, 1]."""
        raise NotImplementedError

    def step_diagnostics(self) -> dict[str, float]:
        """Cheap figures of the last iteration that are not loss terms (logged with the
        terms as ``diag/<name>``).

        By default the adversarial term split by translation (:meth:`_keep_adversarial_parts`):
        ``d_adv/RI`` is the discriminator's loss on the real albedo against x_RI, ``g_adv/RI``
        the generator's on x_RI, and so on; they sum to ``d/adv`` and ``g/adv``. A
        discriminator that wins shows as its ``d_adv`` falling and its ``g_adv`` rising.
        """
        parts = [(f"{role}_adv/{name}", v) for role, named in self._adv_parts.items()
                 for name, v in named.items()]
        if not parts:
            return {}
        values = torch.stack([v.float().reshape(()) for _, v in parts]).tolist()
        return {k: v for (k, _), v in zip(parts, values)}

    def _keep_adversarial_parts(self, role: str, parts: Mapping[str, Tensor],
                                undecided: float | None = None) -> None:
        """Keep the adversarial loss of each translation of the ``role`` ("d" or "g") step,
        detached, for :meth:`step_diagnostics`. Names are the translation's target domain
        then its source: ``"RI"`` is x_RI (albedo from the image), ``"SL"`` x_SL.
        ``undecided``: the D step's :attr:`undecided_d_adv`."""
        self._adv_parts[role] = {k: v.detach() for k, v in parts.items()}
        if undecided is not None:
            self.undecided_d_adv = undecided

    # ----------------------------------------------------------------- losses
    @staticmethod
    def _floats(logs: dict[str, Tensor]) -> dict[str, float]:
        if not logs:
            return {}
        values = torch.stack([v.detach().float().reshape(()) for v in logs.values()]).tolist()
        return dict(zip(logs, values))

    def discriminator_loss(self, model: IntrinsicModel, batch: dict[str, Any]) -> tuple[Tensor, dict[str, float]]:
        """``(weighted total, {term: value})`` of the discriminator step."""
        total, logs = self._d_sum(self.discriminator_terms(model, batch))
        return total, self._floats(logs)

    def generator_loss(self, model: IntrinsicModel, batch: dict[str, Any]) -> tuple[Tensor, dict[str, float]]:
        """``(weighted total, {term: value})`` of the generator step."""
        terms = self.generator_terms(model, batch)
        missing = set(self.generator_term_names) - set(terms)
        if missing:  # pragma: no cover - a programming error in a subclass
            raise RuntimeError(f"{type(self).__name__} did not compute {sorted(missing)}")
        factors = {k: self.weight_factor(k, self.step) for k in self._g_sum.active_terms}
        if all(f == 1.0 for f in factors.values()):
            total, logs = self._g_sum(terms)
        else:  # a scheduled term: this step's weights
            scaled = {k: w * factors.get(k, 1.0) for k, w in self.weights.items()}
            total, logs = weighted_sum(scaled, terms)
        return total, self._floats(logs)
