"""Evaluation of intrinsic image decompositions (the protocol: docs/evaluation.md).

- :func:`evaluate`: score predicted albedos (name -> array / tensor) against a judgment
  set (WHDR pooled and per image, WHDR on E / non-E, macro P / R / F) and, optionally,
  dense ground truth (si-MSE, si-LMSE, DSSIM, shadow-edge WHDR, shadow leakage).
- :func:`evaluate_model`: run a model over a paired dataset folder and score it
  (extra figures through :class:`Scorer` objects).
- :func:`load_judgments`: NTT-IID CSV / IIW JSON judgment sets
  (re-exported from :mod:`liet.data.judgments`).
- :func:`format_table`, :func:`write_json`, :func:`write_csv`: one row per model.
- :func:`fit_threshold`: fit a Retinex baseline's threshold to judgments.
- :mod:`liet.eval.iqa`: no-reference image quality (PIQE; ``liet iqa``).
- :mod:`liet.eval.lidar_path`, :mod:`liet.eval.densifier`: diagnostics of LIET's LiDAR
  path and of IID-LI's densification module (logged by the trainer, reported by ``liet eval``).

Example:
    >>> import numpy as np
    >>> from liet.eval import evaluate
    >>> from liet.data.judgments import ImageJudgments, Judgments
    >>> j = Judgments([ImageJudgments.from_pixels("a", [[0, 0]], [[0, 1]], [1], [1.0], (1, 2))])
    >>> albedo = np.array([[[0.2, 0.2, 0.2], [0.5, 0.5, 0.5]]])   # (H, W, 3) = (1, 2, 3)
    >>> evaluate({"a": albedo}, j)["whdr"]
    0.0
"""

from liet.data.judgments import ImageJudgments, Judgments, load_judgments
from liet.eval.dense import dssim, shadow_leakage, si_lmse, si_mse
from liet.eval.evaluate import (
    EvalBatch,
    Evaluator,
    NothingToScoreError,
    Scorer,
    dataset_encoding,
    evaluate,
    evaluate_model,
    find_judgments,
    list_split,
)
from liet.eval.report import format_table, write_csv, write_json
from liet.eval.thresholds import ThresholdFit, fit_threshold
from liet.eval.whdr import classification_scores, confusion_matrix, linearize, whdr

__all__ = [
    "EvalBatch",
    "Evaluator",
    "ImageJudgments",
    "Judgments",
    "NothingToScoreError",
    "Scorer",
    "ThresholdFit",
    "classification_scores",
    "confusion_matrix",
    "dssim",
    "evaluate",
    "evaluate_model",
    "dataset_encoding",
    "find_judgments",
    "fit_threshold",
    "format_table",
    "linearize",
    "list_split",
    "load_judgments",
    "shadow_leakage",
    "si_lmse",
    "si_mse",
    "whdr",
    "write_csv",
    "write_json",
]
