"""Fitting the thresholds of the Retinex baselines to judgments (:func:`fit_threshold`).

The Retinex baselines (:mod:`liet.models.baselines`) have one free parameter each, the
gradient threshold(s) that tell albedo changes from shading. :func:`fit_threshold` scores
every entry of a grid with the evaluator and keeps the lowest pooled WHDR.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from liet.eval.evaluate import Evaluator
from liet.eval.whdr import _to_float, as_hwc
from liet.models import MODELS
from liet.models.baselines import COLOR_RETINEX_GRID, RETINEX_GRID

__all__ = ["ThresholdFit", "fit_threshold"]


@dataclass
class ThresholdFit:
    """The result of :func:`fit_threshold`.

    Attributes:
        overrides: the best grid entry, as model overrides (e.g. ``{"threshold": 0.1}``).
        whdr: its pooled WHDR.
        scores: every ``(overrides, whdr)`` tried, in grid order.
    """

    overrides: dict[str, float]
    whdr: float
    scores: list[tuple[dict[str, float], float]] = field(default_factory=list)


def _grid_overrides(model_name: str, entry: Any) -> dict[str, float]:
    if isinstance(entry, Mapping):
        return {str(k): float(v) for k, v in entry.items()}
    if isinstance(entry, (tuple, list)):
        if model_name != "color_retinex" or len(entry) != 2:
            raise ValueError(f"grid entry {entry!r}: a pair is (threshold, color_threshold)")
        return {"threshold": float(entry[0]), "color_threshold": float(entry[1])}
    return {"threshold": float(entry)}


def fit_threshold(
    model_name: str,
    images: Mapping[str, Any],
    judgments: Any,
    grid: Sequence[Any] | None = None,
    *,
    encoding: str | None = None,
    delta: float = 0.10,
) -> ThresholdFit:
    """Pick the grid threshold(s) of a Retinex baseline with the lowest pooled WHDR.

    Args:
        model_name: ``"retinex"`` or ``"color_retinex"``.
        images: image name -> input image, (3, H, W) / (H, W, 3) tensor or array in [0, 1].
        judgments: a judgment set (or path) for those images, or a mapping of several
            sets (e.g. ``{"all": ..., "balanced": ...}``), whose pooled WHDRs are averaged.
        grid: candidates: numbers (``threshold``), ``(threshold, color_threshold)`` pairs,
            or override dicts; default :data:`RETINEX_GRID` / :data:`COLOR_RETINEX_GRID`.
        encoding: how to read the albedos for WHDR (as :func:`liet.eval.evaluate`:
            default the judgments' declared encoding, else linear).
        delta: the WHDR ratio margin.

    Returns:
        A :class:`ThresholdFit`; ties go to the earlier grid entry.
    """
    if grid is None:
        grid = COLOR_RETINEX_GRID if model_name == "color_retinex" else RETINEX_GRID
    if not len(grid):
        raise ValueError("fit_threshold needs a non-empty grid")
    tensors = {
        name: torch.from_numpy(
            np.ascontiguousarray(_to_float(as_hwc(img, f"image {name!r}")).transpose(2, 0, 1))
        )[None]
        for name, img in images.items()
    }
    scores: list[tuple[dict[str, float], float]] = []
    for entry in grid:
        overrides = _grid_overrides(model_name, entry)
        model = MODELS.build(model_name, **overrides)
        ev = Evaluator(judgments, delta=delta, encoding=encoding)
        for name, x in tensors.items():
            if ev.wants(name):
                ev.add(name, model.decompose(x)[0][0])
        result = ev.result()
        if "whdr" in result:
            value = result["whdr"]
        else:  # several sets: the mean of their pooled WHDRs
            value = float(np.mean([v for k, v in result.items() if k.endswith("/whdr")]))
        scores.append((overrides, value))
    best = min(
        range(len(scores)),
        key=lambda i: (math.isnan(scores[i][1]), scores[i][1], i),
    )
    return ThresholdFit(dict(scores[best][0]), scores[best][1], scores)
