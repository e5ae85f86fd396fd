"""``liet eval``: score models on a paired dataset folder and print one table.

Examples::

    liet eval --model baseline_s retinex color_retinex --data data/synthetic --split test
    liet eval --checkpoint runs/liet/last.safetensors --data /path/ntt_iid \\
        --judgments /path/ntt_iid/judgments/all.csv --json results.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``eval`` sub-command to the ``liet`` parser."""
    p = subparsers.add_parser(
        "eval",
        help="evaluate models (WHDR, precision / recall / F, dense metrics) on a dataset folder",
        description="Evaluate models on a paired dataset folder (docs/DATA.md layout): WHDR and "
        "precision / recall / F-score on <data>/judgments/{all,extracted}.csv, plus dense "
        "metrics where ground truth exists. Prints one table, rows = models.",
    )
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument(
        "--model",
        nargs="+",
        metavar="NAME",
        help="registered model names (liet.create_model), e.g. retinex baseline_s",
    )
    which.add_argument(
        "--checkpoint", nargs="+", metavar="FILE", help="saved models (liet.load_model)"
    )
    p.add_argument("--data", required=True, metavar="DIR", help="paired dataset folder")
    p.add_argument(
        "--judgments",
        metavar="FILE",
        help="judgment file (CSV / IIW JSON / folder) instead of <data>/judgments/",
    )
    p.add_argument(
        "--split",
        default="test",
        help="split to evaluate (<data>/splits/<split>.txt; default test)",
    )
    p.add_argument("--json", metavar="OUT", help="write all figures as JSON")
    p.add_argument("--csv", metavar="OUT", help="write the numeric figures as CSV")
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    p.add_argument("--batch-size", type=int, default=1, help="images per forward pass")
    p.add_argument(
        "--encoding",
        default=None,
        choices=("linear", "srgb", "gamma"),
        help="how to read model outputs (default: as the dataset's VERSION.json declares; "
        "gamma for the synthetic data, else linear: as given)",
    )
    p.add_argument("--delta", type=float, default=0.10, help="WHDR ratio margin (default 0.10)")
    p.add_argument(
        "--reference-size",
        type=int,
        nargs=2,
        metavar=("ROWS", "COLS"),
        help="size the CSV coordinates refer to (default: the images' own size)",
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import liet
    from liet.eval.evaluate import evaluate_model
    from liet.eval.report import format_table, write_csv, write_json

    if not Path(args.data).is_dir():
        print(f"liet eval: --data {args.data} is not a folder", file=sys.stderr)
        return 2
    specs = (
        [("model", n) for n in args.model]
        if args.model
        else [("checkpoint", f) for f in args.checkpoint]
    )
    results = {}
    for kind, spec in specs:
        try:
            if kind == "model":
                model, row = liet.create_model(spec), spec
            else:
                model = liet.load_model(spec, map_location=args.device)
                row = str(getattr(model, "config", {}).get("name", Path(spec).stem))
                row = f"{row} ({Path(spec).name})"
        except (KeyError, FileNotFoundError, ValueError) as e:
            print(f"liet eval: cannot build {kind} {spec!r}: {e}", file=sys.stderr)
            return 2
        results[row] = evaluate_model(
            model,
            args.data,
            split=args.split,
            batch_size=args.batch_size,
            device=args.device,
            judgments=args.judgments,
            encoding=args.encoding,
            delta=args.delta,
            reference_size=tuple(args.reference_size) if args.reference_size else None,
        )
        missing = {k: v for k, v in results[row].items() if k.endswith("missing") and v}
        if missing:
            print(f"liet eval: {row}: images without prediction: {missing}", file=sys.stderr)
    print(format_table(results))
    if args.json:
        write_json(results, args.json)
    if args.csv:
        write_csv(results, args.csv)
    return 0
