"""``liet eval``: score models on a paired dataset folder and print one table.

Examples::

    liet eval --model baseline_s retinex color_retinex --data data/synthetic --split test
    liet eval --model retinex --checkpoint runs/*/checkpoints/model.safetensors \\
        --data /path/ntt_iid --judgments /path/ntt_iid/judgments/all.csv --json results.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import liet
from liet.cli import add_plugin_option, add_threads_option
from liet.data.errors import DatasetError
from liet.data.judgments import JudgmentFormatError
from liet.eval.densifier import densifier_diagnostics, densifier_warnings, has_densifier
from liet.eval.evaluate import NothingToScoreError, evaluate_model, list_split
from liet.eval.lidar_path import has_lidar_path, lidar_path_diagnostics, lidar_path_warnings
from liet.eval.report import format_table, write_csv, write_json
from liet.runtime import PRECISION_CHOICES, resolve_device

__all__ = ["register", "row_names"]

_PROG = "liet eval"


def _err(msg: str) -> None:
    print(f"{_PROG}: {msg}", file=sys.stderr)


def _checkpoint_label(path: Path) -> list[str]:
    """The path parts that tell a checkpoint apart, innermost last: the run folder for
    ``<run>/checkpoints/model.safetensors``, plus the file stem when it is not ``model``."""
    parts = list(path.parts[:-1])
    if parts and parts[-1] == "checkpoints":
        parts = parts[:-1]
    if path.stem != "model" or not parts:
        parts.append(path.stem)
    return [p for p in parts if p not in ("", ".", "/")] or [path.stem]


def row_names(specs: list[tuple[str, str, str]]) -> list[str]:
    """Unique table rows for ``(kind, spec, model name)`` triples.

    A registered model's row is its name. A checkpoint's row is ``"<model> (<label>)"``,
    where the label is its run folder (``runs/<run>/checkpoints/model.safetensors`` ->
    ``<run>``); checkpoints that would share a row get longer labels (more parent folders),
    and the same file given twice gets ``#2``, ``#3``... so no row replaces another.

    Example:
        >>> row_names([("model", "retinex", "retinex"),
        ...            ("checkpoint", "runs/a/checkpoints/model.safetensors", "liet"),
        ...            ("checkpoint", "old/a/checkpoints/model.safetensors", "liet"),
        ...            ("checkpoint", "runs/b/checkpoints/model.safetensors", "liet")])
        ['retinex', 'liet (runs/a)', 'liet (old/a)', 'liet (b)']
    """
    labels = [_checkpoint_label(Path(spec)) if kind == "checkpoint" else [spec]
              for kind, spec, _ in specs]
    depth = [1] * len(specs)

    def row(i: int) -> str:
        kind, _, name = specs[i]
        if kind != "checkpoint":
            return labels[i][0]
        return f"{name} ({'/'.join(labels[i][-depth[i]:])})"

    while True:
        rows = [row(i) for i in range(len(specs))]
        grow = False
        for r in set(rows):
            same = [k for k, o in enumerate(rows) if o == r]
            if len({tuple(labels[k]) for k in same}) < 2:
                continue  # no clash, or the same file given twice (numbered below)
            for k in same:
                if specs[k][0] == "checkpoint" and depth[k] < len(labels[k]):
                    depth[k] += 1
                    grow = True
        if not grow:
            break
    seen: dict[str, int] = {}
    out = []
    for r in rows:
        seen[r] = seen.get(r, 0) + 1
        out.append(r if seen[r] == 1 else f"{r} #{seen[r]}")
    return out


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``eval`` sub-command to the ``liet`` parser."""
    p = subparsers.add_parser(
        "eval",
        help="evaluate models (WHDR, precision / recall / F, dense metrics) on a dataset folder",
        description="Evaluate registered models and saved checkpoints on a paired dataset "
        "folder (docs/data.md layout) and print one table, a row per model: WHDR and "
        "precision / recall / F-score on <data>/judgments/all.csv ('all') and balanced.csv "
        "(or NTT-IID's extracted.csv: 'balanced'), plus dense metrics where ground truth "
        "exists (docs/evaluation.md). Exit status 0, or 2 when something cannot be read or "
        "there is nothing to score.",
    )
    p.add_argument(
        "--model", nargs="+", default=[], metavar="NAME",
        help="registered model names (liet.create_model), e.g. retinex baseline_s",
    )
    p.add_argument(
        "--checkpoint", nargs="+", default=[], metavar="FILE",
        help="saved models (liet.load_model), e.g. runs/<run>/checkpoints/model.safetensors; "
             "rows are named by run folder",
    )
    p.add_argument("--data", required=True, metavar="DIR", help="paired dataset folder")
    p.add_argument(
        "--judgments",
        metavar="FILE",
        help="judgment file (NTT-IID CSV, IIW JSON or a folder of them) instead of "
             "<data>/judgments/",
    )
    p.add_argument(
        "--split",
        default="test",
        help="split to evaluate: <data>/splits/<split>.txt (default test; without "
             "splits/test.txt every image of <data>/image is evaluated)",
    )
    p.add_argument("--json", metavar="OUT", help="write all figures as JSON")
    p.add_argument("--csv", metavar="OUT", help="write the numeric figures as CSV")
    p.add_argument("--device", default="cpu", help="torch device: cpu, cuda, cuda:N, auto")
    p.add_argument("--precision", default="fp32", choices=PRECISION_CHOICES,
                   help="bf16 runs the models under torch.autocast; auto: bf16 where the "
                        "device computes it natively, else fp32 (default fp32)")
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
        help="image size the CSV coordinates refer to (default: the size the dataset "
             "declares; 500 600 for NTT-IID's own files; else the images' own sizes)",
    )
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bars on stderr (default: when stderr is a terminal)")
    add_threads_option(p)
    add_plugin_option(p)
    p.set_defaults(func=_run)


def _build(kind: str, spec: str, device: str) -> Any:
    if kind == "model":
        model = liet.create_model(spec)
        if any(True for _ in model.parameters()):
            print(f"warning: model {spec!r} has learned parameters and was built with RANDOM "
                  "weights; pass --checkpoint FILE for trained ones", file=sys.stderr)
        return model
    return liet.load_model(spec, map_location=device)


def _check_data(args: argparse.Namespace) -> str | None:
    """Why the folder cannot be evaluated as asked (one line), or None."""
    data = Path(args.data)
    if not data.is_dir():
        return f"--data {data} is not a folder"
    if not (data / "image").is_dir():
        return f"--data {data} has no image/ folder (expected the paired layout of docs/data.md)"
    if args.judgments is not None and not Path(args.judgments).exists():
        return f"--judgments {args.judgments}: no such file"
    return None


def _run(args: argparse.Namespace) -> int:
    if not args.model and not args.checkpoint:
        _err("give at least one --model NAME or --checkpoint FILE")
        return 2
    problem = _check_data(args)
    if problem:
        _err(problem)
        return 2
    try:
        device = resolve_device(args.device)
        names = list_split(args.data, args.split)
    except (ValueError, FileNotFoundError) as e:
        _err(str(e))
        return 2
    split_file = Path(args.data) / "splits" / f"{args.split}.txt"

    # build every model first (cheap): a bad name or checkpoint fails before any scoring
    specs = [("model", n) for n in args.model] + [("checkpoint", f) for f in args.checkpoint]
    models = []
    for kind, spec in specs:
        try:
            model = _build(kind, spec, device)
        except (KeyError, FileNotFoundError, ValueError) as e:
            msg = str(e).strip("'\"")
            if msg.startswith("unknown ") or ": unknown " in msg:
                msg += " -- if your own code registers it, load it with --plugin MODULE"
            _err(f"cannot build {kind} {spec!r}: {msg}")
            return 2
        name = str(getattr(model, "config", {}).get("name", type(model).__name__))
        models.append((kind, spec, name, model))
    rows = row_names([(k, s, n) for k, s, n, _ in models])

    results: dict[str, dict[str, Any]] = {}
    for row, (_, _, _, model) in zip(rows, models):
        try:
            results[row] = evaluate_model(
                model,
                args.data,
                split=args.split,
                batch_size=args.batch_size,
                device=device,
                precision=args.precision,
                judgments=args.judgments,
                encoding=args.encoding,
                delta=args.delta,
                reference_size=tuple(args.reference_size) if args.reference_size else "auto",
                progress=args.progress,
            )
        except NothingToScoreError as e:
            _err(f"{e} (--judgments FILE)")
            return 2
        except (DatasetError, JudgmentFormatError, FileNotFoundError, ValueError) as e:
            first = (str(e).strip().splitlines() or [type(e).__name__])[0]
            _err(f"{row}: {first}")
            return 2
        if has_lidar_path(model) and (Path(args.data) / "lidar").is_dir():
            # LIET: what its LiDAR path says, and warnings if it is inverted or uninformative
            results[row].update(lidar_path_diagnostics(
                model, args.data, args.split, device=device, judgments=args.judgments,
                encoding=args.encoding, delta=args.delta,
                reference_size=tuple(args.reference_size) if args.reference_size else "auto"))
            for warning in lidar_path_warnings(results[row]):
                print(f"{_PROG}: {row}: warning: {warning}", file=sys.stderr)
        if has_densifier(model) and (Path(args.data) / "lidar").is_dir():
            # IID-LI: does its densification module fill the LiDAR better than nearest return?
            results[row].update(densifier_diagnostics(model, args.data, args.split, device=device))
            for warning in densifier_warnings(results[row]):
                print(f"{_PROG}: {row}: warning: {warning}", file=sys.stderr)
        missing = {k: v for k, v in results[row].items() if k.endswith("missing") and v}
        if missing:
            print(f"{_PROG}: {row}: images without prediction: {missing}", file=sys.stderr)
    if args.split == "test" and not split_file.is_file():
        print(f"{_PROG}: no {split_file}: evaluated every image of {Path(args.data) / 'image'} "
              f"({len(names)})", file=sys.stderr)
    print(format_table(results))
    try:
        if args.json:
            write_json(results, args.json)
        if args.csv:
            write_csv(results, args.csv)
    except OSError as e:
        _err(f"cannot write the results: {e}")
        return 2
    return 0
