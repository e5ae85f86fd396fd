"""TrainTransform: joint geometry, exact sparse values, determinism, jitter on the image only."""

from __future__ import annotations

import pytest
import torch

from liet.data import TrainTransform


def _item(h: int = 60, w: int = 80) -> dict:
    """An item whose image encodes each pixel's column and whose LiDAR is sparse."""
    cols = torch.arange(w, dtype=torch.float32).expand(h, w) / (w - 1)
    image = torch.stack([cols, cols, torch.rand(h, w)])
    mask = (torch.rand(1, h, w) < 0.15).float()
    lidar = mask * (0.1 + 0.9 * cols)
    return {"image": image, "lidar": lidar, "mask": mask, "albedo": image.clone(), "name": "x"}


def test_shapes_and_passthrough():
    out = TrainTransform(crop=(32, 48), resize=50)(_item())
    assert out["image"].shape == (3, 32, 48) and out["albedo"].shape == (3, 32, 48)
    assert out["lidar"].shape == (1, 32, 48) and out["mask"].shape == (1, 32, 48)
    assert out["name"] == "x"


def test_sparse_maps_keep_exact_values_and_stay_aligned():
    torch.manual_seed(0)
    item = _item()
    for resize in (None, 45, 120):
        out = TrainTransform(crop=40, resize=resize)(item)
        assert set(out["mask"].unique().tolist()) <= {0.0, 1.0}
        values = set(item["lidar"].unique().tolist())
        assert set(out["lidar"].unique().tolist()) <= values  # nearest: no blending
        assert torch.all(out["lidar"][out["mask"] == 0] == 0)
        assert torch.all(out["lidar"][out["mask"] == 1] > 0)
        # the LiDAR value encodes the column like the image does: geometry is joint
        valid = out["mask"][0] == 1
        from_lidar = (out["lidar"][0][valid] - 0.1) / 0.9
        assert torch.allclose(from_lidar, out["image"][0][valid], atol=0.06)
        assert torch.equal(out["albedo"], out["image"])


def test_flip_reverses_columns():
    item = _item()
    torch.manual_seed(0)
    seen = set()
    for _ in range(12):
        out = TrainTransform(crop=None, flip=True)(item)
        flipped = bool(out["image"][0, 0, 0] > out["image"][0, 0, -1])
        seen.add(flipped)
        ref = item["lidar"].flip(-1) if flipped else item["lidar"]
        assert torch.equal(out["lidar"], ref)
    assert seen == {True, False}


def test_deterministic_with_a_seed():
    t = TrainTransform(crop=32, resize=48, jitter=0.2)
    item = _item()
    torch.manual_seed(5)
    a = t(item)
    torch.manual_seed(5)
    b = t(item)
    for k in ("image", "lidar", "mask"):
        assert torch.equal(a[k], b[k])


def test_jitter_changes_the_image_only():
    item = _item()
    torch.manual_seed(1)
    plain = TrainTransform(crop=None, flip=False)(item)
    torch.manual_seed(1)
    jit = TrainTransform(crop=None, flip=False, jitter=0.4)(item)
    assert not torch.allclose(plain["image"], jit["image"])
    assert torch.equal(plain["albedo"], jit["albedo"])
    assert torch.equal(plain["lidar"], jit["lidar"])
    assert 0 <= jit["image"].min() and jit["image"].max() <= 1


def test_small_inputs_are_scaled_up_to_cover_the_crop():
    out = TrainTransform(crop=64)(_item(40, 50))
    assert out["image"].shape == (3, 64, 64) and out["mask"].shape == (1, 64, 64)


def test_domain_items_and_bad_arguments():
    out = TrainTransform(crop=16)({"image": torch.rand(3, 20, 30), "name": "d"})
    assert set(out) == {"image", "name"} and out["image"].shape == (3, 16, 16)
    with pytest.raises(ValueError, match="resize"):
        TrainTransform(crop=64, resize=32)
    with pytest.raises(ValueError, match="size"):
        TrainTransform(crop=8)({"image": torch.rand(3, 20, 30), "lidar": torch.rand(1, 10, 30)})
