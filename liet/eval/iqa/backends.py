"""Pluggable image-quality metrics: PIQE built in, learned metrics only from local weights.

The LIET paper (Table 2) rates albedos with MANIQA, TReS, MUSIQ, HyperIQA and DBCNN. Their
weights are network downloads under a non-commercial licence (pyiqa), so liet neither ships
nor fetches them. A user who has such a metric locally plugs it in:

- :func:`register_backend` with any callable ``image (3, H, W) float32 [0, 1] -> float``
  (e.g. a wrapper around a model the user loaded), or
- :func:`iqa_backend` ``(name, weights="maniqa.pt2")`` with a local module file that maps a
  (1, 3, H, W) [0, 1] batch to a score: a ``torch.export`` archive (``.pt2``) or a
  TorchScript file (other extensions).

Asking for such a metric without either raises :class:`IQABackendError` saying so. BRISQUE
and NIQE are offered the same way: no suitable package ships their model parameters (an
SVR trained on LIVE, the pristine-image statistics) for offline use. piq downloads its
BRISQUE SVR at run time; the ``brisque`` package needs libsvm built from source and
unpickles its scaling parameters; OpenCV's quality module is in contrib and wants the
model files separately; pyiqa is non-commercial and downloads its weights.

Example:
    >>> from liet.eval.iqa import register_backend, score
    >>> import torch
    >>> _ = register_backend("mean_gray", lambda x: float(x.mean()), higher_is_better=True,
    ...                      overwrite=True)
    >>> score(torch.full((3, 16, 16), 0.25), metrics=("mean_gray",))
    {'mean_gray': 0.25}
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import Tensor

from .piqe import piqe

__all__ = [
    "EXTERNAL_METRICS",
    "Backend",
    "IQABackendError",
    "available_metrics",
    "iqa_backend",
    "register_backend",
]


class IQABackendError(RuntimeError):
    """A metric that needs weights or parameters nobody has supplied."""


@dataclass(frozen=True)
class Backend:
    """A metric: ``fn(image) -> float`` with image (3, H, W) float32 in [0, 1] on the CPU."""

    name: str
    fn: Callable[[Tensor], float]
    higher_is_better: bool
    description: str = ""

    def __call__(self, image: Tensor) -> float:
        return float(self.fn(image))


#: Metrics liet knows of but cannot compute without user-supplied weights / parameters.
EXTERNAL_METRICS: dict[str, str] = {
    "maniqa": "MANIQA (Yang et al. 2022), higher = better",
    "tres": "TReS (Golestaneh et al. 2022), higher = better",
    "musiq": "MUSIQ (Ke et al. 2021), higher = better",
    "hyperiqa": "HyperIQA (Su et al. 2020), higher = better",
    "dbcnn": "DBCNN (Zhang et al. 2020), higher = better",
    "brisque": "BRISQUE (Mittal et al. 2012): needs a trained SVR model, lower = better",
    "niqe": "NIQE (Mittal et al. 2013): needs pristine-image statistics, lower = better",
}

_BACKENDS: dict[str, Backend] = {
    "piqe": Backend("piqe", piqe, higher_is_better=False,
                    description="PIQE (Venkatanath et al. 2015), 0-100, lower = better"),
}


def register_backend(name: str, fn: Callable[[Tensor], float], *, higher_is_better: bool,
                     description: str = "", overwrite: bool = False) -> Backend:
    """Make metric ``name`` available to :func:`liet.eval.iqa.score`.

    Args:
        name: metric name (lower case is used).
        fn: ``image (3, H, W) float32 [0, 1] -> float``.
        higher_is_better: the metric's direction (reported beside the figures).
        description: one line for listings.
        overwrite: replace an existing registration (otherwise an error).
    """
    key = name.lower()
    if key in _BACKENDS and not overwrite:
        raise ValueError(f"IQA metric {key!r} is already registered (pass overwrite=True)")
    backend = Backend(key, fn, higher_is_better, description or EXTERNAL_METRICS.get(key, ""))
    _BACKENDS[key] = backend
    return backend


def _load_module(name: str, weights: Path) -> Callable[[Tensor], Tensor]:
    """A local module file: ``.pt2`` = torch.export archive, else TorchScript."""
    if not weights.is_file():
        raise IQABackendError(f"weights file for IQA metric {name!r} not found: {weights}")
    try:
        if weights.suffix == ".pt2":
            return torch.export.load(str(weights)).module()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)  # TorchScript is deprecated
            return torch.jit.load(str(weights), map_location="cpu").eval()
    except Exception as e:  # both loaders raise RuntimeError and friends
        raise IQABackendError(
            f"{weights}: not a TorchScript module or torch.export archive ({e}); liet loads "
            "learned IQA weights only as such files or through register_backend(name, fn)"
        ) from e


def _module_backend(name: str, weights: Path, higher_is_better: bool) -> Backend:
    module = _load_module(name, weights)

    def fn(image: Tensor) -> float:
        with torch.no_grad():
            out = module(image[None].float())
        return float(torch.as_tensor(out).reshape(-1)[0])

    return register_backend(name, fn, higher_is_better=higher_is_better, overwrite=True,
                            description=f"{EXTERNAL_METRICS.get(name, name)} from {weights}")


def iqa_backend(name: str, weights: str | os.PathLike | None = None, *,
                higher_is_better: bool | None = None) -> Backend:
    """The metric called ``name``; with ``weights``, first load it from that local file.

    Args:
        name: ``"piqe"``, a registered metric, or one of :data:`EXTERNAL_METRICS`.
        weights: a local module file mapping a (1, 3, H, W) [0, 1] batch to a score: a
            ``.pt2`` torch.export archive (export it with dynamic H, W) or a TorchScript
            file (``torch.jit.save``); registered under ``name``. Nothing is downloaded.
        higher_is_better: direction of a metric loaded from ``weights`` (default: True
            for the learned metrics, False for brisque / niqe).

    Raises:
        IQABackendError: an unknown metric, or a learned one without weights (the message
            explains how to supply them).
    """
    key = name.lower()
    if weights is not None:
        hib = higher_is_better if higher_is_better is not None else key not in ("brisque", "niqe")
        return _module_backend(key, Path(weights), hib)
    if key in _BACKENDS:
        return _BACKENDS[key]
    if key in EXTERNAL_METRICS:
        raise IQABackendError(
            f"IQA metric {key!r} ({EXTERNAL_METRICS[key]}) needs model weights / parameters "
            "that liet does not ship or download. Supply them locally: "
            f"liet.eval.iqa.iqa_backend({key!r}, weights='path/to/{key}.pt2') for a torch.export "
            "archive or TorchScript file, or liet.eval.iqa.register_backend({key!r}, fn, higher_is_better=...) with your "
            "own callable. Built in and offline: 'piqe'."
        )
    raise IQABackendError(
        f"unknown IQA metric {name!r}; available: {', '.join(available_metrics())}; "
        f"known but needing local weights: {', '.join(EXTERNAL_METRICS)}"
    )


def available_metrics() -> list[str]:
    """Metrics that can be computed now (built in or registered)."""
    return sorted(_BACKENDS)
