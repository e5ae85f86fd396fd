"""Which test images make a model's shadow leakage: each image's share of the pooled figure.

The evaluation's ``shadow_leakage`` (:func:`liet.eval.dense.shadow_leakage_terms`) pools
over the materials of all images: ``sum(n_m * ratio_m) / sum(n_m)``, with ``ratio_m`` the
median albedo gray inside cast shadow over the median outside and ``n_m`` the material's
in-shadow pixels. A ratio has no upper bound: where a model crushes the lit part of a
material to black, the denominator vanishes and one image can decide the pooled figure.
This script scores a checkpoint on a split with :func:`liet.eval.evaluate_model` and
breaks the pooled leakage down by image, so that a figure far from 1 can be told apart
from a degenerate albedo::

    python benchmarks/leakage_by_image.py runs/study/runs/liet_anchored/ideal/seed1/checkpoints/model.safetensors \\
        ~/.cache/liet/synthetic-v2-ideal --top 5

It prints the pooled leakage (equal to ``liet eval``'s), the pooled leakage without the
image that contributes most, and per image its share of the numerator, its own ratio, its
weight, the median linear gray of the albedo and the share of albedo pixels darker than
one 8-bit code (1/255 of the stored range).
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

if __name__ == "__main__" and Path(sys.path[0] or os.curdir).resolve() == Path(__file__).resolve().parent:
    sys.path[0] = str(Path(__file__).resolve().parents[1])  # this checkout's liet

import numpy as np  # noqa: E402
import torch  # noqa: E402

from liet.eval import Evaluator, dense, evaluate_model  # noqa: E402
from liet.eval.evaluate import dataset_encoding  # noqa: E402
from liet.eval.whdr import as_hwc, linearize  # noqa: E402


@dataclass(frozen=True)
class ImageLeakage:
    """One image's terms of the pooled leakage.

    Attributes:
        name: the image name.
        numerator: ``sum_m n_m * ratio_m`` over the image's counted materials.
        weight: ``sum_m n_m`` (in-shadow pixels of the counted materials; 0: none counts).
        median_gray: median linear gray level of the predicted albedo over the image
            (at the prediction's resolution).
        dark_share: share of the albedo's pixels whose stored gray is below 1/255.
    """

    name: str
    numerator: float
    weight: float
    median_gray: float
    dark_share: float

    @property
    def ratio(self) -> float:
        """The image's own leakage (NaN when no material counts)."""
        return self.numerator / self.weight if self.weight > 0 else float("nan")


class LeakageByImage:
    """A :class:`liet.eval.Scorer` that keeps each image's leakage terms.

    Each image is scored by its own :class:`liet.eval.Evaluator` (same encoding and
    leakage options as the pooled one), so the images' terms are the evaluator's own and
    sum to its pooled figure.

    Args:
        encoding: how the stored values encode light (:func:`liet.eval.whdr.linearize`).
        **options: ``leakage_levels``, ``leakage_min_pixels``, ``leakage_margin`` of
            :class:`liet.eval.Evaluator` (its defaults).
    """

    needs_lidar = False

    def __init__(self, encoding: str = "linear", **options: Any) -> None:
        self.encoding = encoding
        self.options = options
        self.images: list[ImageLeakage] = []

    def add(self, model: torch.nn.Module, batch: Any) -> None:
        for name, albedo, truth in zip(batch.names, batch.albedo, batch.ground_truth):
            if truth.get("albedo") is None or truth.get("shadow") is None:
                continue
            ev = Evaluator(None, encoding=self.encoding, **self.options)
            ev.add(name, albedo, gt_albedo=truth["albedo"], shadow_mask=truth["shadow"])
            num, den = ev.leakage_terms
            stored = as_hwc(albedo, f"albedo of {name!r}").astype(np.float64)
            linear_gray = dense.gray(linearize(stored, self.encoding))
            self.images.append(ImageLeakage(name, num, den, float(np.median(linear_gray)),
                                            float(np.mean(stored.mean(-1) < 1 / 255))))

    def result(self) -> dict[str, Any]:
        return {"leakage_by_image": list(self.images)}


def pooled(images: list[ImageLeakage]) -> float:
    """The pooled leakage of ``images`` (NaN when no material counts in any)."""
    den = sum(i.weight for i in images)
    return sum(i.numerator for i in images) / den if den > 0 else float("nan")


def leakage_by_image(model: torch.nn.Module | str | os.PathLike, root: str | os.PathLike,
                     split: str = "test", device: str = "cpu") -> tuple[float, list[ImageLeakage]]:
    """Score ``model`` (a decomposition model or a checkpoint file) on ``root``'s ``split``.

    Returns:
        ``(the evaluator's shadow_leakage, the images' terms, largest numerator first)``;
        NaN and no images where the split has no albedo and shadow ground truth.
    """
    import liet

    if not isinstance(model, torch.nn.Module):
        model = liet.load_model(model)
    model.eval()
    scorer = LeakageByImage(dataset_encoding(root))
    with torch.inference_mode():
        result = evaluate_model(model, root, split, device=device, scorers=[scorer])
    return result.get("shadow_leakage", float("nan")), sorted(scorer.images, key=lambda i: -i.numerator)


def report(total: float, images: list[ImageLeakage], top: int) -> str:
    """A Markdown report: the pooled figure, without the top image, and the top images."""
    num = sum(i.numerator for i in images)
    lines = [f"pooled shadow leakage: {total:.3f} over {len(images)} images"]
    if len(images) > 1:
        lines.append(f"without the image contributing most ({images[0].name}): "
                     f"{pooled(images[1:]):.3f}")
    lines += ["",
              "| image | share of the numerator | its leakage | weight (px) | median gray (linear) "
              "| albedo pixels < 1/255 |",
              "|---|---|---|---|---|---|"]
    for i in images[:top]:
        lines.append(f"| {i.name} | {i.numerator / num if num else float('nan'):.1%} | "
                     f"{i.ratio:.2f} | {i.weight:.0f} | {i.median_gray:.4f} | {i.dark_share:.1%} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint", type=Path, help="a model file (liet.save_model's safetensors)")
    ap.add_argument("root", type=Path, help="dataset folder with albedo/ and shadow/ ground truth")
    ap.add_argument("--split", default="test")
    ap.add_argument("--top", type=int, default=5, help="images listed (largest share first)")
    ap.add_argument("--device", default="cpu")
    a = ap.parse_args(argv)
    total, images = leakage_by_image(a.checkpoint, a.root, a.split, a.device)
    if not images:
        print(f"{a.root}: no image of split {a.split!r} has albedo/ and shadow/ ground truth",
              file=sys.stderr)
        return 1
    print(report(total, images, a.top))
    return 0


if __name__ == "__main__":
    torch.set_num_threads(1)
    sys.exit(main())
