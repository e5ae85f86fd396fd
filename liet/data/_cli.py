"""``liet`` sub-commands of the data package: ``synth``, ``prepare-kitti``, ``check-data``."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from liet.data.domains import domain_dataset
from liet.data.errors import DatasetError
from liet.data.judgments import JUDGMENT_SETS, JudgmentFormatError, load_judgments
from liet.data.kitti import prepare_kitti
from liet.data.paired import PairedDataset
from liet.data.synthetic import SyntheticConfig, ensure_synthetic_dataset, read_stamp

__all__ = ["register"]


def _size(text: str) -> tuple[int, int]:
    try:
        h, w = text.lower().split("x")
        return int(h), int(w)
    except ValueError as e:
        raise argparse.ArgumentTypeError(
            f"size must look like 240x320 (rows x columns), got {text!r}"
        ) from e


def _synth(args: argparse.Namespace) -> int:
    defaults = SyntheticConfig()
    height, width = args.size or (defaults.height, defaults.width)
    params: dict[str, Any] = {
        "n_train": defaults.n_train if args.n_train is None else args.n_train,
        "n_test": defaults.n_test if args.n_test is None else args.n_test,
        "n_domain": defaults.n_domain if args.n_domain is None else args.n_domain,
        "height": height,
        "width": width,
        "seed": args.seed,
        "lidar": args.lidar,
    }
    try:
        root = ensure_synthetic_dataset(
            args.out, workers=args.workers, progress=not args.quiet, force=args.force, **params
        )
    except (DatasetError, ValueError, TypeError) as e:
        print(f"liet synth: {e}", file=sys.stderr)
        return 1
    stamp = read_stamp(root) or {}
    print(root)
    if not args.quiet:
        print(json.dumps({"seconds": stamp.get("seconds"), **stamp.get("stats", {})}))
    return 0


def _prepare_kitti(args: argparse.Namespace) -> int:
    try:
        coverage = prepare_kitti(args.root, args.out, ids=args.ids)
    except DatasetError as e:
        print(f"liet prepare-kitti: {e}", file=sys.stderr)
        return 1
    for frame, frac in coverage.items():
        print(f"{frame}: LiDAR covers {100 * frac:.2f} % of the pixels")
    print(f"wrote {len(coverage)} frame(s) to {args.out} (listed in splits/train.txt)")
    return 0


def _check_data(args: argparse.Namespace) -> int:
    split = None if args.split == "all" else args.split
    lines = []
    try:
        ds = PairedDataset(args.root, split=split)
        stats = ds.check(progress=args.progress)
        gt = ", ".join(stats["ground_truth"]) or "none"
        lines.append(f"{stats['items']} items (split {args.split}): image + LiDAR "
                     f"(returns on {100 * stats['lidar_fraction']:.1f} % of the pixels), "
                     f"ground truth: {gt}")
        folder = ds.root / "judgments"
        for set_name, files in JUDGMENT_SETS.items():
            path = next((folder / f for f in files if (folder / f).is_file()), None)
            if path is not None:
                j = load_judgments(path)
                lines.append(f"judgments {set_name} ({path.name}): {j.num_judgments} on "
                             f"{len(j)} images")
        if args.domains:
            for domain in ("albedo", "shade"):
                lines.append(f"domain {domain}: {len(domain_dataset(args.domains, domain))} "
                             "images")
    except (DatasetError, JudgmentFormatError, FileNotFoundError) as e:
        print(f"liet check-data: {e}", file=sys.stderr)
        return 1
    print(f"no problems in {ds.root}:")
    for line in lines:
        print(f"  {line}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the data sub-commands to the ``liet`` parser."""
    p = subparsers.add_parser(
        "synth",
        help="generate (or reuse) the embedded synthetic image + LiDAR dataset",
        description="Generate the synthetic dataset into --out (default: the shared cache, "
        "$LIET_SYNTHETIC_DIR or ~/.cache/liet/synthetic-v<k>-<mode>). An up-to-date dataset "
        "is reused.",
    )
    p.add_argument(
        "--out", default=None, help="dataset folder (default: the cache used by the recipes)"
    )
    p.add_argument("--n-train", type=int, default=None, help="training scenes (default 2000)")
    p.add_argument(
        "--n-test", type=int, default=None, help="test scenes with judgments (default 100)"
    )
    p.add_argument(
        "--n-domain", type=int, default=None, help="unpaired samples per domain (default 400)"
    )
    p.add_argument(
        "--size", type=_size, default=None, metavar="HxW", help="image size (default 240x320)"
    )
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument(
        "--lidar",
        default="intensity",
        metavar="MODE",
        help="LiDAR sensor mode: intensity (raw return with range and incidence falloff, "
        "default), reflectivity (calibrated 905 nm reflectance) or ideal (gray visible "
        "albedo at the LiDAR points, a control); see docs/data.md",
    )
    p.add_argument("--workers", type=int, default=None, help="processes (default min(2, CPUs))")
    p.add_argument("--force", action="store_true", help="regenerate even if up to date")
    p.add_argument("--quiet", action="store_true", help="no progress bar or statistics")
    p.set_defaults(func=_synth)

    p = subparsers.add_parser(
        "prepare-kitti",
        help="project KITTI Velodyne scans into their images (paired layout)",
        description="Read <root>/image_2, velodyne, calib and write image/, lidar/ (16-bit), "
        "mask/ and splits/train.txt under --out. A bad frame stops the import; the frames "
        "before it are complete and listed in splits/train.txt.",
    )
    p.add_argument("--root", required=True, help="KITTI folder with image_2/, velodyne/, calib/")
    p.add_argument("--out", required=True, help="output dataset folder")
    p.add_argument("--ids", nargs="+", default=None, help="frame ids (default: every scan)")
    p.set_defaults(func=_prepare_kitti)

    p = subparsers.add_parser(
        "check-data",
        help="read every item of a paired dataset and report problems",
        description="Read every item of a paired dataset (and its judgment files) once; "
        "list the problems found (exit status 1), or say 'no problems' with the counts.",
    )
    p.add_argument("--root", required=True, help="paired dataset folder")
    p.add_argument("--split", default="all", help="train, test or all (default all)")
    p.add_argument(
        "--domains", default=None, help="also open the albedo/shade domains under this folder"
    )
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: when stderr is a terminal)")
    p.set_defaults(func=_check_data)
