"""``liet iqa DIR``: mean no-reference quality of the decompositions in a folder.

Examples::

    liet iqa out/                       # PIQE of out/*_albedo.png
    liet iqa out/ --pattern '*_shade.png' --per-image
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import torch

from liet.data.errors import DatasetError
from liet.data.io import read_image
from liet.eval.iqa import IQABackendError, iqa_backend

__all__ = ["register"]


def _iqa(args: argparse.Namespace) -> int:
    folder = Path(args.dir)
    if not folder.is_dir():
        print(f"error: folder not found: {folder}", file=sys.stderr)
        return 2
    try:
        backends = [iqa_backend(m) for m in args.metrics]
    except IQABackendError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    files = sorted(p for p in folder.glob(args.pattern) if p.is_file())
    if not files:
        print(f"error: no files match {args.pattern!r} in {folder}", file=sys.stderr)
        return 1
    values: dict[str, list[float]] = {b.name: [] for b in backends}
    per_image: dict[str, dict[str, float]] = {}
    failed = 0
    for f in files:
        try:
            image = torch.from_numpy(read_image(f)).permute(2, 0, 1)
        except DatasetError as e:
            print(f"error: {e}", file=sys.stderr)
            failed += 1
            continue
        per_image[f.name] = {}
        for b in backends:
            v = b(image)
            values[b.name].append(v)
            per_image[f.name][b.name] = v
        if args.per_image:
            print(f"{f.name}  " + "  ".join(f"{k} {v:.2f}" for k, v in per_image[f.name].items()))
    n = len(per_image)
    means = {k: (sum(v) / len(v) if v else math.nan) for k, v in values.items()}
    for b in backends:
        direction = "higher" if b.higher_is_better else "lower"
        print(f"{b.name}: {means[b.name]:.2f} (mean of {n} image(s) {args.pattern} in {folder}; "
              f"{direction} = better)")
    if args.json:
        Path(args.json).write_text(json.dumps({"mean": means, "images": per_image}, indent=2))
    return 1 if failed else 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``iqa`` sub-command to the ``liet`` parser."""
    p = sub.add_parser(
        "iqa",
        help="mean no-reference image quality (PIQE) of the *_albedo.png files of a folder",
        description="Score the images of a folder matching --pattern with no-reference "
                    "image-quality metrics and print the mean of each (PIQE: 0-100, lower = "
                    "better). Learned metrics need weights registered through liet.eval.iqa.",
    )
    p.add_argument("dir", metavar="DIR", help="folder (e.g. the output of liet decompose)")
    p.add_argument("--pattern", default="*_albedo.png", help="file glob (default *_albedo.png)")
    p.add_argument("--metrics", nargs="+", default=["piqe"], metavar="NAME",
                   help="metrics to compute (default piqe)")
    p.add_argument("--per-image", action="store_true", help="also print each image's figures")
    p.add_argument("--json", metavar="OUT", help="write the figures as JSON")
    p.set_defaults(func=_iqa)
