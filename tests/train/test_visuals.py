"""PNG grids: layout, cividis LiDAR panels, masks."""

from __future__ import annotations

import cv2
import numpy as np
import torch

from liet.train.visuals import cividis, make_grid, save_grid


def test_cividis_matches_opencv_and_blacks_out_the_mask():
    gray = np.linspace(0, 1, 12, dtype=np.float32).reshape(3, 4)
    mask = np.ones_like(gray)
    mask[0, 0] = 0
    rgb = cividis(gray, mask)
    ref = cv2.applyColorMap(np.rint(gray * 255).astype(np.uint8), cv2.COLORMAP_CIVIDIS)[..., ::-1]
    assert rgb.shape == (3, 4, 3) and rgb.dtype == np.uint8
    assert (rgb[0, 0] == 0).all() and (rgb[1:] == ref[1:]).all()


def test_grid_layout(tmp_path):
    panels = {"input": torch.rand(3, 3, 64, 80), "lidar": torch.rand(3, 1, 64, 80),
              "dense4": torch.rand(3, 4, 32, 40)}
    grid = make_grid(panels, {"lidar": torch.ones(3, 1, 64, 80)}, max_rows=2)
    assert grid.shape == (14 + 2 * 128, 3 * 160, 3)  # 64-pixel crops shown at 128
    path = save_grid(tmp_path / "g.png", panels)
    assert cv2.imread(str(path)).shape == (14 + 3 * 128, 3 * 160, 3)
