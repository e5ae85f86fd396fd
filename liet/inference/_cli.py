"""``liet decompose``, ``liet export`` and ``liet ls``.

Examples::

    liet decompose photos/ extra.jpg --checkpoint runs/liet-20250101-120000/checkpoints/model.safetensors --out out/
    liet decompose photos/ --model retinex --out out/ --max-side 1024 --side-by-side
    liet decompose scans/image --checkpoint iid_li.safetensors --lidar scans/lidar --out out/
    liet export --checkpoint runs/liet-20250101-120000/checkpoints/model.safetensors --onnx liet.onnx --size 256x320
    liet ls
"""

from __future__ import annotations

import argparse
import sys

from tqdm.auto import tqdm

import liet
from liet.cli import add_plugin_option, add_threads_option
from liet.data.io import IMAGE_EXTENSIONS
from liet.inference.decompose import (
    OutputFolderError,
    check_output_folder,
    decompose_files,
    load_inference_model,
)
from liet.inference.export import ExportError, export_onnx
from liet.inference.listing import format_listing, list_recipes, model_info, recipes_dir
from liet.runtime import PRECISION_CHOICES

__all__ = ["register"]


def _err(msg: str) -> None:
    print(f"error: {msg}", file=sys.stderr)


def _size(text: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HxW, e.g. 256x320, got {text!r}") from None
    if h < 4 or w < 4:
        raise argparse.ArgumentTypeError(f"size must be at least 4x4, got {text!r}")
    return h, w


def _positive(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


# ------------------------------------------------------------------------- decompose
def _plugin_hint(msg: str) -> str:
    if msg.startswith("unknown ") or "unknown architecture" in msg or ": unknown " in msg:
        return (msg + " -- if your own code registers it, load that module with "
                "--plugin MODULE (or install it under the 'liet.plugins' entry points)")
    return msg


def _decompose(args: argparse.Namespace) -> int:
    def warn(msg: str) -> None:
        print(f"warning: {msg}", file=sys.stderr)

    try:
        check_output_folder(args.out)  # before the model is loaded: fail fast
        model = load_inference_model(args.model, args.checkpoint, args.device, warn=warn)
    except (ValueError, KeyError, FileNotFoundError) as e:  # WeightsError is a ValueError
        _err(_plugin_hint(str(e).strip("'\"")))
        return 2
    if getattr(model, "needs_lidar", False) and args.lidar is None:
        name = model.config.get("name", type(model).__name__)
        _err(f"model {name!r} needs LiDAR intensity at inference: pass --lidar DIR, a folder "
             "of <name>.png 16-bit intensity maps (mask: DIR/../mask/<name>.png if present, "
             "else intensity > 0)")
        return 2

    results = []
    skipped: list[tuple] = []

    def report(res) -> None:
        results.append(res)
        if not res.ok:
            tqdm.write(f"error: {res.error}", file=sys.stderr)

    try:
        decompose_files(
            model, args.inputs, args.out, lidar_dir=args.lidar, max_side=args.max_side,
            side_by_side=args.side_by_side, batch_size=args.batch_size, device=args.device,
            precision=args.precision, progress=args.progress, on_result=report,
            on_skip=lambda path, why: skipped.append((path, why)),
        )
    except KeyboardInterrupt:
        done = sum(r.ok for r in results)
        print(f"liet decompose: interrupted; {done} image(s) finished before, their outputs "
              f"are in {args.out}", file=sys.stderr)
        return 130
    except (OutputFolderError, ValueError) as e:
        _err(str(e))
        return 2
    if skipped:
        print(f"skipped {len(skipped)} folder entr{'y' if len(skipped) == 1 else 'ies'}:",
              file=sys.stderr)
        for path, why in skipped:
            print(f"  {path}: {why}", file=sys.stderr)
    failed = [r for r in results if not r.ok]
    done = len(results) - len(failed)
    if not results:
        exts = "/".join(e.lstrip(".") for e in IMAGE_EXTENSIONS)
        _err(f"no input images found (folders are searched for {exts} files)")
        return 1
    if done:
        print(f"decomposed {done} of {len(results)} image(s) into {args.out}")
    if failed:
        print(f"{len(failed)} failed" + ("" if done else f"; nothing was written to {args.out}")
              + ":", file=sys.stderr)
        for r in failed:
            print(f"  {r.path}", file=sys.stderr)
        return 1
    return 0


def _add_decompose(sub: argparse._SubParsersAction) -> None:
    exts = ", ".join(e.lstrip(".") for e in IMAGE_EXTENSIONS)
    p = sub.add_parser(
        "decompose",
        help="decompose photos into <name>_albedo.png and <name>_shade.png",
        description=(
            f"Decompose images (files, or folders of {exts} files, non-recursive; other "
            "entries are listed as skipped) into 8-bit <name>_albedo.png and "
            "<name>_shade.png (round(x * 255)). Learned models need H and W of at least "
            "13 pixels at their default configs; --max-side shrinks the longer side first (area "
            "interpolation) and the outputs are written at that size. Images of the same "
            "size share batches. An unreadable file is reported and skipped; the exit status "
            "is 1 if any failed, 2 for a usage error, 130 when interrupted (finished images "
            "are kept; nothing is left half-written)."
        ),
    )
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="image files and/or folders")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--model", metavar="NAME",
                       help="registered model with default config and RANDOM weights "
                            "(for parameter-free baselines such as retinex)")
    which.add_argument("--checkpoint", metavar="FILE", help="trained model (.safetensors)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder (created when the first image is written)")
    p.add_argument("--lidar", metavar="DIR",
                   help="IID-LI: folder of <name>.png 16-bit LiDAR intensity (value / 65535); "
                        "valid pixels from DIR/../mask/<name>.png if present, else value > 0")
    p.add_argument("--max-side", type=_positive, metavar="N",
                   help="shrink so the longer side is at most N pixels before inference")
    p.add_argument("--side-by-side", action="store_true",
                   help="also write <name>_side.png: input | albedo | shade")
    p.add_argument("--batch-size", type=_positive, default=1, metavar="N",
                   help="images per forward pass (same-size images only; default 1)")
    p.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"),
                   help="default auto: cuda if available")
    p.add_argument("--precision", default="fp32", choices=PRECISION_CHOICES,
                   help="bf16 runs under torch.autocast; auto: bf16 where the device computes "
                        "it natively, else fp32 (default fp32)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: when stderr is a terminal)")
    add_threads_option(p)
    add_plugin_option(p)
    p.set_defaults(func=_decompose)


# ------------------------------------------------------------------------- export
def _export(args: argparse.Namespace) -> int:
    try:
        model = load_inference_model(checkpoint=args.checkpoint, device="cpu")
    except (ValueError, KeyError, FileNotFoundError) as e:
        _err(_plugin_hint(str(e).strip("'\"")))
        return 2
    try:
        report = export_onnx(model, args.onnx, opset=args.opset, example_size=args.size,
                             check=not args.no_check, atol=args.atol)
    except (ExportError, ModuleNotFoundError, ValueError) as e:
        _err(str(e))
        return 1
    name = model.config.get("name", type(model).__name__)
    print(f"wrote {report.path}: {name}, opset {report.opset}, input 'image' (B, 3, H, W) in "
          "[0, 1], outputs 'albedo', 'shade'; dynamic B, H, W (padding is in the graph)")
    if report.max_abs_diff is None:
        print("check skipped" + ("" if args.no_check else " (onnxruntime not installed)"))
    else:
        sizes = ", ".join(f"{b}x3x{h}x{w}" for b, h, w in report.checked_sizes)
        print(f"onnxruntime vs PyTorch on {sizes}: max abs diff {report.max_abs_diff:.3g} "
              f"(<= {args.atol:g})")
    return 0


def _add_export(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="export a model's image-only inference path to ONNX",
        description=(
            "Export LIET / USI3D (any image-only model) to ONNX: input 'image' (B, 3, H, W) "
            "in [0, 1], outputs 'albedo' and 'shade', dynamic B, H and W (the graph pads H and "
            "W to a multiple of 4 itself). When onnxruntime is installed the graph is checked "
            "against PyTorch (fails if the max abs diff exceeds --atol). Models that need "
            "LiDAR (IID-LI) cannot be exported."
        ),
    )
    p.add_argument("--checkpoint", required=True, metavar="FILE", help="model (.safetensors)")
    p.add_argument("--onnx", required=True, metavar="OUT", help="ONNX file to write")
    p.add_argument("--opset", type=int, default=17, help="ONNX opset (default 17)")
    p.add_argument("--size", type=_size, default=(256, 256), metavar="HxW",
                   help="example input size for tracing and the check (default 256x256)")
    p.add_argument("--atol", type=float, default=1e-3, help="allowed max abs diff (1e-3)")
    p.add_argument("--no-check", action="store_true", help="skip the onnxruntime check")
    add_plugin_option(p)
    p.set_defaults(func=_export)


# ------------------------------------------------------------------------- ls
def _ls(args: argparse.Namespace) -> int:
    models = [model_info(n) for n in liet.list_models()]
    root = recipes_dir()
    print(format_listing(models, liet.models.list_parts(), list_recipes(root), root))
    return 0


def _add_ls(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "ls",
        help="list models (with parameter counts), parts, recipes and presets",
        description="List the registered models (parameter count at the default config), "
                    "the registered parts, and the repository's recipes with their presets "
                    "(the first comment line of each config = its launch command).",
    )
    add_plugin_option(p)
    p.set_defaults(func=_ls)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``decompose``, ``export`` and ``ls`` to the ``liet`` parser."""
    _add_decompose(sub)
    _add_export(sub)
    _add_ls(sub)
