"""PNG grids of what a model makes of a batch: one row per sample, one column per panel.

Panels are (B, C, H, W) tensors in [0, 1]; one-channel panels (LiDAR intensity,
densified intensity) are drawn in the cividis colour map (``cv2.COLORMAP_CIVIDIS``, as in
LIET's figures), with pixels outside their mask black. Each column is labelled.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import Tensor

from .checkpoint import atomic_write_bytes

__all__ = ["cividis", "make_grid", "save_grid", "to_uint8_rgb"]


def cividis(gray01: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """(H, W) values in [0, 1] -> (H, W, 3) uint8 RGB in cividis; black where ``mask`` is 0."""
    u8 = np.clip(np.rint(gray01 * 255.0), 0, 255).astype(np.uint8)
    rgb = cv2.cvtColor(cv2.applyColorMap(u8, cv2.COLORMAP_CIVIDIS), cv2.COLOR_BGR2RGB)
    if mask is not None:
        rgb[mask <= 0.5] = 0
    return rgb


def to_uint8_rgb(x: Tensor, mask: Tensor | None = None) -> np.ndarray:
    """(C, H, W) in [0, 1] (C = 1, 3 or 4: the first 3 are shown) -> (H, W, 3) uint8 RGB."""
    x = x.detach().float().cpu().clamp(0, 1)
    if x.shape[0] == 1:
        m = None if mask is None else mask.detach().float().cpu()[0].numpy()
        return cividis(x[0].numpy(), m)
    return np.clip(np.rint(x[:3].permute(1, 2, 0).numpy() * 255.0), 0, 255).astype(np.uint8)


def make_grid(
    panels: dict[str, Tensor], masks: dict[str, Tensor] | None = None, max_rows: int = 4,
    min_side: int = 128,
) -> np.ndarray:
    """Lay ``panels`` (name -> (B, C, H, W) in [0, 1], same B, H, W) out as a labelled grid.

    Args:
        panels: the columns, in order.
        masks: optional name -> (B, 1, H, W) validity mask of one-channel panels.
        max_rows: at most this many samples.
        min_side: enlarge panels smaller than this (nearest neighbour).

    Returns:
        (rows * H' + label, columns * W', 3) uint8 RGB, with panels shown at least
        ``min_side`` pixels high (small crops are enlarged, nearest neighbour).
    """
    masks = masks or {}
    names = list(panels)
    first = panels[names[0]]
    b, h, w = min(first.shape[0], max_rows), first.shape[-2], first.shape[-1]
    scale = max(1, -(-min_side // h))
    h, w = h * scale, w * scale
    label_h = 14
    grid = np.full((label_h + b * h, len(names) * w, 3), 255, np.uint8)
    for j, name in enumerate(names):
        x, m = panels[name][:b], masks.get(name)
        if x.shape[-2:] != (h, w):
            x = torch.nn.functional.interpolate(x.float(), size=(h, w), mode="nearest")
        if m is not None and m.shape[-2:] != (h, w):
            m = torch.nn.functional.interpolate(m[:b].float(), size=(h, w), mode="nearest")
        for i in range(b):
            grid[label_h + i * h : label_h + (i + 1) * h, j * w : (j + 1) * w] = to_uint8_rgb(
                x[i], None if m is None else m[i]
            )
        cv2.putText(grid, name[: max(1, w // 7)], (j * w + 2, label_h - 3),
                    cv2.FONT_HERSHEY_PLAIN, 0.8, (0, 0, 0), 1, cv2.LINE_AA)
    return grid


def save_grid(
    path: str | os.PathLike,
    panels: dict[str, Tensor],
    masks: dict[str, Tensor] | None = None,
    max_rows: int = 4,
) -> Path:
    """Write :func:`make_grid` as a PNG (atomically); returns the path."""
    grid = make_grid(panels, masks, max_rows)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover - cv2 failure
        raise RuntimeError(f"cannot encode PNG for {path}")
    path = Path(path)
    atomic_write_bytes(path, buf.tobytes())
    return path
