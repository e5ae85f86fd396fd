"""Tiny checkpoints and a folder of test photos for the inference tests."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

import liet

SMALL = dict(dim=8, style_dim=4, mlp_dim=16, n_layer=3)


def _smooth_rgb(h: int, w: int, seed: int) -> np.ndarray:
    """A smooth, textured (H, W, 3) uint8 RGB image."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w] / max(h, w)
    base = [0.5 + 0.4 * np.sin(2 * np.pi * (rng.uniform(1, 3) * xx + rng.uniform(1, 3) * yy + p))
            for p in rng.uniform(0, 1, 3)]
    img = np.stack(base, -1) + rng.normal(0, 0.02, (h, w, 3))
    return np.rint(np.clip(img, 0, 1) * 255).astype(np.uint8)


@pytest.fixture(autouse=True)
def _one_thread():
    """Tiny models are all per-op overhead: one thread is faster, and immune to the
    OpenMP slow-down (x100+) that two threads suffer when the cores are shared."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="session")
def tiny_liet(tmp_path_factory) -> Path:
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "liet_tiny.safetensors"
    liet.save_model(liet.create_model("liet", **SMALL), path)
    return path


@pytest.fixture(scope="session")
def tiny_iid_li(tmp_path_factory) -> Path:
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "iid_li_tiny.safetensors"
    liet.save_model(liet.create_model("iid_li", **SMALL), path)
    return path


@pytest.fixture
def photos(tmp_path) -> Path:
    """odd.png 37x50 RGB, rgba.png 40x44 RGBA, gray16.png 36x36 16-bit gray, broken.png."""
    d = tmp_path / "photos"
    d.mkdir()
    rgb = _smooth_rgb(37, 50, 0)
    cv2.imwrite(str(d / "odd.png"), rgb[:, :, ::-1])
    rgba = np.concatenate([_smooth_rgb(40, 44, 1), np.full((40, 44, 1), 128, np.uint8)], -1)
    cv2.imwrite(str(d / "rgba.png"), rgba[:, :, [2, 1, 0, 3]])
    gray16 = (np.linspace(0, 65535, 36 * 36).reshape(36, 36)).astype(np.uint16)
    cv2.imwrite(str(d / "gray16.png"), gray16)
    (d / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n this is not really a PNG")
    (d / "notes.txt").write_text("not an image; ignored in folders")
    return d


@pytest.fixture
def model_args(tiny_liet) -> list[str]:
    """``--model retinex`` when the baseline is registered, else a tiny learned checkpoint."""
    if "retinex" in liet.list_models():
        return ["--model", "retinex"]
    return ["--checkpoint", str(tiny_liet)]
