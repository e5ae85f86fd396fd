"""Fixtures of the data tests: tiny paired layouts and one small synthetic dataset."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from liet.data.io import write_image, write_lidar, write_mask
from liet.data.synthetic import SyntheticConfig, generate_synthetic_dataset

#: The small synthetic dataset shared by the synthetic tests (generated once per session).
SMALL = SyntheticConfig(n_train=3, n_test=6, n_domain=2, height=96, width=128, seed=7)


def make_paired(
    root: Path,
    names: tuple[str, ...] = ("a", "b", "c"),
    size: tuple[int, int] = (24, 32),
    *,
    masks: bool = False,
    seed: int = 0,
) -> Path:
    """Write a tiny paired dataset: random RGB images, sparse 16-bit LiDAR maps."""
    rng = np.random.default_rng(seed)
    h, w = size
    for name in names:
        write_image(root / "image" / f"{name}.png", rng.random((h, w, 3)))
        valid = rng.random((h, w)) < 0.2
        lidar = np.where(valid, rng.uniform(0.05, 1.0, (h, w)), 0.0)
        write_lidar(root / "lidar" / f"{name}.png", lidar)
        if masks:
            write_mask(root / "mask" / f"{name}.png", valid)
    return root


@pytest.fixture
def paired_root(tmp_path: Path) -> Path:
    return make_paired(tmp_path / "ds")


@pytest.fixture(scope="session")
def synth_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("synthetic") / "ds"
    generate_synthetic_dataset(root, SMALL, workers=1, progress=False)
    return root
