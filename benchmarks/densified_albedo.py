"""How well IID-LI's densified LiDAR map orders the judged pairs, used as the albedo itself.

IID-LI's main networks read the sparse LiDAR through its densification module. This script
scores that map as a gray albedo (``liet.eval.densifier.DensifiedLidarAlbedo``) with the
study's figures, beside the checkpoint's own albedo and beside nearest-return fill of the
same returns (``liet.eval.lidar_path.LidarFillAlbedo``, no parameters)::

    python benchmarks/densified_albedo.py ~/.cache/liet/synthetic-v2-ideal \\
        runs/study_fp32/runs/iid_li_dense_detach/ideal/seed0/checkpoints/model.safetensors

With the ``ideal`` sensor the returns hold the gray true albedo, so nearest fill is what a
densifier of those returns can give without learning; a densified map that scores far below
it is the densifier's loss, not the sensor's.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

if __name__ == "__main__" and Path(sys.path[0] or os.curdir).resolve() == Path(__file__).resolve().parent:
    sys.path[0] = str(Path(__file__).resolve().parents[1])  # this checkout's liet

import torch  # noqa: E402

import liet  # noqa: E402
from liet.eval import evaluate_model  # noqa: E402
from liet.eval.densifier import DensifiedLidarAlbedo  # noqa: E402
from liet.eval.lidar_path import lidar_fill_figures  # noqa: E402

#: The figures reported (keys of ``liet.eval.evaluate_model``).
KEYS = ("balanced/whdr", "all/whdr", "balanced/whdr_shadow_edge", "shadow_leakage")


def densified_albedo_figures(root: str | os.PathLike, checkpoints: list[str | os.PathLike],
                             split: str = "test") -> dict[str, dict[str, float]]:
    """``{row: {figure: value}}``: nearest-return fill, then per checkpoint its densified map
    as the albedo and its own albedo (``<path>`` and ``<path> (model)``); NaN where the split
    has no judgments of a figure's kind (no cast-shadow edge, say)."""
    def pick(figures: dict) -> dict[str, float]:  # NaN: a figure the split cannot give
        return {k: float(figures.get(k, float("nan"))) for k in KEYS}

    rows = {"nearest-return fill": pick(lidar_fill_figures(root, split))}
    for path in checkpoints:
        model = liet.load_model(path).eval()
        with torch.inference_mode():
            dense = evaluate_model(DensifiedLidarAlbedo(model), root, split)
            own = evaluate_model(model, root, split)
        rows[f"{path}"], rows[f"{path} (model)"] = pick(dense), pick(own)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", type=Path, help="dataset folder (image/, lidar/, albedo/, judgments)")
    ap.add_argument("checkpoints", nargs="*", help="IID-LI checkpoints (.safetensors)")
    ap.add_argument("--split", default="test")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    a = ap.parse_args(argv)
    rows = densified_albedo_figures(a.root, a.checkpoints, a.split)
    print("| albedo | " + " | ".join(KEYS) + " |")
    print("|---" * (len(KEYS) + 1) + "|")
    for name, figures in rows.items():
        print(f"| {name} | " + " | ".join(f"{figures[k]:.3f}" for k in KEYS) + " |")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    torch.set_num_threads(1)
    sys.exit(main())
