"""Fixtures of the data tests: tiny paired layouts, one small synthetic dataset and a
constructed one-wall scene for the LiDAR physics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from liet.data.io import write_image, write_lidar, write_mask
from liet.data.synthetic import SyntheticConfig, generate_synthetic_dataset
from liet.data.synthetic.scene import Camera, Materials, Scene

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


def wall_scene(
    distance: float,
    yaw: float = 0.0,
    *,
    size: tuple[int, int] = (96, 128),
    sun_blocked: bool = False,
) -> tuple[Scene, int]:
    """A level camera 1.7 m above an asphalt plane, facing a wide painted wall whose face
    lies ``distance`` metres ahead (normal towards the camera), turned by ``yaw`` degrees;
    optionally a second box between the sun and the wall casts a shadow on it.

    Returns the scene and the wall's material index.
    """
    h, w = size
    mats = Materials()
    mats.add("sky", (0.5, 0.6, 0.8), 0.0, 0.0, 0.0)
    asphalt = mats.add("asphalt", (0.08, 0.08, 0.08), 0.5, 0.0, 1.0)
    wall = mats.add("wall", (0.55, 0.12, 0.08), 0.5, 0.0, 1.0)  # a red paint
    a = math.radians(yaw)
    forward = np.array([math.sin(a), 0.0, math.cos(a)])
    right = np.array([math.cos(a), 0.0, -math.sin(a)])
    focal = w / (2 * math.tan(math.radians(35.0)))
    camera = Camera(
        np.array([0.0, 1.7, 0.0]),
        forward,
        right,
        np.cross(forward, right),
        focal,
        w / 2,
        h / 2,
        h,
        w,
        a,
    )
    lo = [[-300.0, 0.0, distance]]
    hi = [[300.0, 80.0, distance + 1.0]]
    if sun_blocked:  # a tall slab behind the camera, between the sun and the wall
        lo.append([-300.0, 0.0, -6.0])
        hi.append([300.0, 60.0, -5.0])
    nb = len(lo)
    scene = Scene(
        camera=camera,
        sun=np.array([0.0, 0.6, -0.8]),  # behind the camera: lights the wall's face
        ambient=np.array([0.15, 0.17, 0.2]),
        sun_color=np.array([0.8, 0.75, 0.65]),
        materials=mats,
        box_lo=np.array(lo),
        box_hi=np.array(hi),
        box_side=np.full(nb, wall, np.int32),
        box_top=np.full(nb, wall, np.int32),
        box_glass=np.full(nb, -1, np.int32),
        box_windows=np.zeros((nb, 5)),
        cyl=np.zeros((0, 5)),
        cyl_mat=np.zeros(0, np.int32),
        ell=np.zeros((0, 6)),
        ell_mat=np.zeros(0, np.int32),
        road_half=300.0,
        sidewalk=1.0,
        ground_mats={
            k: asphalt for k in ("asphalt", "sidewalk", "curb", "verge_left", "verge_right")
        },
        paint_rects=np.zeros((0, 7)),
        paint_tris=np.zeros((0, 7)),
        sky_colors=np.array([[0.6, 0.7, 0.8], [0.1, 0.3, 0.7]]),
    )
    return scene, wall
