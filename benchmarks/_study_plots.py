"""The study's pictures (used by ``benchmarks/reproduce.py``): the learning curves
(matplotlib) and the decomposition figure (test scenes with the most cast shadow, or
prepared KITTI frames).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._study_report import CURVE_METRICS, curves_of, mean_curve
from benchmarks._study_runs import ANY_MODE, Entry, Run

__all__ = ["learning_curves_png", "decomposition_figure", "most_shadowed"]

_MODE_STYLE = {"ideal": "-", "reflectivity": ":", "intensity": "--", ANY_MODE: "-"}


def learning_curves_png(path: Path, entries: Sequence[Entry], runs: Sequence[Run],
                        modes: Sequence[str],
                        references: Mapping[str, tuple[str, float]] | None = None) -> Path | None:
    """Balanced WHDR and shadow-edge WHDR against the iteration: one line per entry and
    mode (the seed mean) with a band from the lowest to the highest seed; ``references``:
    ``{metric: (label, value)}`` drawn as horizontal dotted lines (e.g. Retinex).
    Returns ``path``, or ``None`` when no run logged an evaluation."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(CURVE_METRICS), figsize=(11, 4), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    drawn = 0
    for ax, (metric, label) in zip(axes[0], CURVE_METRICS):
        for i, entry in enumerate(entries):
            for mode in ([ANY_MODE] if entry.lidar_free else modes):
                per_seed = curves_of(runs, entry.name, modes[0] if mode == ANY_MODE else mode,
                                     metric)
                if not per_seed:
                    continue
                mc = mean_curve(per_seed)
                steps = sorted(mc)
                mean = [mc[s]["mean"] for s in steps]
                color = colors[i % len(colors)]
                ax.plot(steps, mean, _MODE_STYLE.get(mode, "-"), color=color, marker=".",
                        label=f"{entry.name} ({mode}, n={len(per_seed)})")
                if len(per_seed) > 1:
                    ax.fill_between(steps, [mc[s]["min"] for s in steps],
                                    [mc[s]["max"] for s in steps], color=color, alpha=0.15,
                                    linewidth=0)
                drawn += 1
        ref = (references or {}).get(metric)
        if ref is not None:
            ax.axhline(ref[1], color="gray", linestyle=":", linewidth=1)
            ax.annotate(ref[0], (0.99, ref[1]), xycoords=("axes fraction", "data"),
                        ha="right", va="bottom", fontsize=7, color="gray")
        ax.set_xlabel("iteration")
        ax.set_ylabel(f"test {label}")
        ax.set_title(f"{label} (seed mean, band: min-max)", fontsize=9)
        ax.grid(alpha=0.3)
    if not drawn:
        plt.close(fig)
        return None
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)), fontsize=7,
               frameon=False)
    fig.tight_layout(rect=(0, 0.06 + 0.035 * ((len(labels) - 1) // 4), 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def most_shadowed(root: Path, n: int = 3, split: str = "test") -> list[str]:
    """The ``n`` test scenes with the largest cast-shadow area (``shadow/<name>.png``)."""
    from liet.data.io import read_mask

    names = (root / "splits" / f"{split}.txt").read_text().split()
    area = {name: float(read_mask(root / "shadow" / f"{name}.png").mean()) for name in names}
    return sorted(names, key=lambda name: (-area[name], name))[:n]


def _lidar_tile(lidar: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Sparse returns grown to 3 x 3 so they show at print size, cividis; black: none."""
    import cv2

    grown = cv2.dilate(np.where(mask, lidar, 0).astype(np.float32), np.ones((3, 3)))
    seen = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3))) > 0
    bgr = cv2.applyColorMap((grown.clip(0, 1) * 255).round().astype(np.uint8),
                            cv2.COLORMAP_CIVIDIS)
    bgr[~seen] = 0
    return bgr[:, :, ::-1]


def _u8(t: Any) -> np.ndarray:
    """(3, H, W) tensor in [0, 1] -> (H, W, 3) uint8 RGB."""
    return (t.detach().float().clamp(0, 1).permute(1, 2, 0).cpu().numpy() * 255).round().astype(
        np.uint8)


def _tiles(root: Path, name: str, models: Mapping[str, Any], ground_truth: bool
           ) -> tuple[list[str], list[np.ndarray]]:
    import torch

    from liet.data.io import read_image, read_lidar, read_mask
    from liet.eval.lidar_path import LidarPathAlbedo, has_lidar_path

    image_path = next(p for p in sorted((root / "image").glob(f"{name}.*")))
    image = torch.from_numpy(read_image(image_path)).permute(2, 0, 1)
    lidar_np = read_lidar(root / "lidar" / f"{name}.png")
    mask_path = root / "mask" / f"{name}.png"
    mask_np = read_mask(mask_path) if mask_path.is_file() else lidar_np > 0
    lidar = torch.from_numpy(lidar_np)[None, None]
    mask = torch.from_numpy(mask_np.astype(np.float32))[None, None]
    labels = ["input", "LiDAR (cividis)"]
    tiles = [_u8(image), _lidar_tile(lidar_np, mask_np)]
    if ground_truth:
        labels.append("true albedo")
        tiles.append(_u8(torch.from_numpy(read_image(root / "albedo" / f"{name}.png"))
                         .permute(2, 0, 1)))
    for label, model in models.items():
        kw = {"lidar": lidar, "mask": mask} if model.needs_lidar else {}
        with torch.no_grad():
            albedo, shade = model.decompose(image[None], **kw)
        labels.append(f"{label}|albedo x_RI")
        tiles.append(_u8(albedo[0]))
        if has_lidar_path(model):
            with torch.no_grad():
                x_rl, _ = LidarPathAlbedo(model).decompose(image[None], lidar, mask)
            labels.append(f"{label}|LiDAR path x_RL")
            tiles.append(_u8(x_rl[0]))
        labels.append(f"{label}|shade x_SI")
        tiles.append(_u8(shade[0]))
    return labels, tiles


def _text(width: int, height: int, label: str) -> np.ndarray:
    import cv2

    panel = np.full((height, width, 3), 255, np.uint8)
    for j, line in enumerate(label.split("|")):
        cv2.putText(panel, line, (3, 14 + 14 * j), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1,
                    cv2.LINE_AA)
    return panel


def _compose(labels: Sequence[str], rows: Sequence[Sequence[np.ndarray]], scale: float,
             transpose: bool = False) -> np.ndarray:
    """One row per scene with the labels above the columns; ``transpose``: one row per
    label (written at its left), one column per scene (for wide frames such as KITTI's)."""
    import cv2

    h0, w0 = rows[0][0].shape[:2]
    w, h = max(1, round(w0 * scale)), max(1, round(h0 * scale))
    tiles = [[cv2.resize(t, (w, h), interpolation=cv2.INTER_AREA) for t in row] for row in rows]
    if transpose:
        return np.vstack([np.hstack([_text(130, h, label), *(row[i] for row in tiles)])
                          for i, label in enumerate(labels)])
    head = np.hstack([_text(w, 34, label) for label in labels])
    return np.vstack([head, *(np.hstack(row) for row in tiles)])


def decomposition_figure(path: Path, root: Path, names: Sequence[str],
                         models: Mapping[str, Any], ground_truth: bool = True,
                         max_bytes: int = 1_500_000, min_tile: int = 150) -> Path:
    """Input, LiDAR, (true albedo,) then each model's albedo x_RI, LiDAR-path albedo x_RL
    (models with a LiDAR path) and shade x_SI, one row per scene of ``names``; labelled
    columns (frames more than twice as wide as high: one column per scene, labelled
    rows). Tiles shrink until the PNG is under ``max_bytes`` (not below ``min_tile``
    pixels wide)."""
    import cv2

    labels, rows = None, []
    for name in names:
        labels, tiles = _tiles(root, name, models, ground_truth)
        rows.append(tiles)
    assert labels is not None, "no scenes"
    h0, w0 = rows[0][0].shape[:2]
    transpose = w0 > 2 * h0
    scale = 1.0
    while True:
        picture = _compose(labels, rows, scale, transpose)
        ok, data = cv2.imencode(".png", picture[:, :, ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 9])
        if len(data) <= max_bytes or w0 * scale * 0.85 < min_tile:
            break
        scale *= 0.85
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data.tobytes())
    return path
