"""``liet convert-usi3d GEN.pt [DIS.pt] OUT.safetensors``."""

from __future__ import annotations

import argparse
import sys

from .convert import from_usi3d
from .weights import WeightsError, save_model


def _convert(args: argparse.Namespace) -> int:
    extra = {}
    if args.activ:
        extra["activ"] = args.activ
    if args.pad_type:
        extra["pad_type"] = args.pad_type
    try:
        model = from_usi3d(args.gen, args.dis, **extra)
        save_model(model, args.out)
    except (OSError, WeightsError) as e:
        # a missing, unreadable or foreign .pt, or an unwritable OUT: one line, no traceback;
        # save_model writes OUT atomically, so nothing is left behind
        print(f"liet convert-usi3d: error: {e}", file=sys.stderr)
        return 1
    n = sum(p.numel() for p in model.parameters())
    print(f"wrote {args.out}: usi3d, {n:,} parameters, dim {model.config['dim']}, "
          f"style_dim {model.config['style_dim']}" + ("" if args.dis else " (discriminators not converted)"))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "convert-usi3d",
        help="convert a released USI3D checkpoint to a liet safetensors file",
        description="Convert USI3D's gen_*.pt (and optionally dis_*.pt) into a liet usi3d model.",
    )
    p.add_argument("paths", nargs="+", metavar="PATH", help="GEN.pt [DIS.pt] OUT.safetensors")
    p.add_argument("--activ", default=None, help="generator activation if not relu")
    p.add_argument("--pad-type", default=None, help="padding if not reflect")

    def run(args: argparse.Namespace) -> int:
        if len(args.paths) not in (2, 3):
            p.error("expected GEN.pt [DIS.pt] OUT.safetensors")
        args.gen, args.out = args.paths[0], args.paths[-1]
        args.dis = args.paths[1] if len(args.paths) == 3 else None
        return _convert(args)

    p.set_defaults(func=run)
