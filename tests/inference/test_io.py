"""Photos as tensors, writing results, resizing, input collection, LiDAR lookup.

The image reader itself (formats, EXIF, non-ASCII paths, errors) is tested with
liet.data.io.read_image in tests/data/test_io.py; here its tensor form.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from liet.data import DatasetError, read_image
from liet.inference import (
    ImageReadError,
    collect_inputs,
    read_image_tensor,
    resize_max_side,
    write_image,
)
from liet.inference.io import read_lidar_for


def test_read_8bit_rgb_channel_order(tmp_path):
    rgb = np.zeros((4, 5, 3), np.uint8)
    rgb[..., 0] = 255  # pure red
    cv2.imwrite(str(tmp_path / "red.png"), rgb[:, :, ::-1])
    x = read_image_tensor(tmp_path / "red.png")
    assert x.shape == (3, 4, 5) and x.dtype == torch.float32
    assert torch.equal(x[0], torch.ones(4, 5)) and x[1:].abs().max() == 0


def test_read_16bit_gray_and_rgba(photos):
    g = read_image_tensor(photos / "gray16.png")
    assert g.shape == (3, 36, 36)
    assert torch.equal(g[0], g[1]) and torch.equal(g[1], g[2])
    assert g.min() == 0 and g.max() == 1  # 65535 -> 1
    a = read_image_tensor(photos / "rgba.png")
    assert a.shape == (3, 40, 44) and 0 <= a.min() and a.max() <= 1


def test_read_errors_name_the_file(photos, tmp_path):
    assert ImageReadError is DatasetError  # one error type for every unusable input file
    with pytest.raises(DatasetError, match="broken.png.*not a readable image"):
        read_image_tensor(photos / "broken.png")
    with pytest.raises(DatasetError, match="not found.*missing.png"):
        read_image_tensor(tmp_path / "missing.png")
    (tmp_path / "empty.jpg").write_bytes(b"")
    with pytest.raises(DatasetError, match="empty.jpg"):
        read_image_tensor(tmp_path / "empty.jpg")


def test_tensor_is_the_data_readers_array(photos):
    """One reader: the tensor form holds exactly the values liet.data.read_image returns."""
    for name in ("odd.png", "rgba.png", "gray16.png"):
        x = read_image_tensor(photos / name)
        assert torch.equal(x, torch.from_numpy(read_image(photos / name)).permute(2, 0, 1))


def test_write_round_trip_rounds_to_8bit(tmp_path):
    x = torch.tensor([0.0, 0.2, 0.5, 1.0, 1.7, -0.3]).reshape(1, 2, 3).expand(3, 2, 3)
    write_image(tmp_path / "o.png", x)
    back = cv2.imread(str(tmp_path / "o.png"), cv2.IMREAD_UNCHANGED)
    assert back.dtype == np.uint8 and back.shape == (2, 3, 3)
    assert back[..., 0].ravel().tolist() == [0, 51, 128, 255, 255, 0]  # round(x * 255), clamped
    write_image(tmp_path / "g.png", torch.full((5, 6), 0.5))  # gray (H, W)
    assert cv2.imread(str(tmp_path / "g.png"), cv2.IMREAD_UNCHANGED).shape == (5, 6)
    with pytest.raises(ValueError, match="write_image"):
        write_image(tmp_path / "bad.png", torch.zeros(2, 4, 4))
    with pytest.raises(ValueError, match="cannot encode"):
        write_image(tmp_path / "bad.xyz", torch.zeros(3, 4, 4))
    # written under a temporary name and renamed: nothing else is left in the folder
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.png", "o.png"]


def test_resize_max_side_keeps_aspect():
    x = torch.rand(3, 37, 50)
    y = resize_max_side(x, 20)
    assert y.shape == (3, 15, 20)  # round(37 * 0.4) = 15
    assert resize_max_side(x, 64) is x and resize_max_side(x, None) is x
    flat = resize_max_side(torch.full((3, 40, 80), 0.25), 10)
    assert flat.shape == (3, 5, 10) and torch.allclose(flat, torch.tensor(0.25))


def test_collect_inputs(photos, tmp_path):
    sub = photos / "nested"
    sub.mkdir()
    write_image(sub / "deep.png", torch.zeros(3, 4, 4))
    write_image(photos / "B.JPG", torch.zeros(3, 4, 4))
    for ext in (".bmp", ".tif"):  # what the dataset loaders read, decompose reads too
        cv2.imwrite(str(photos / f"scan{ext}"), np.zeros((4, 4, 3), np.uint8))
    (photos / ".hidden.png").write_bytes(b"")
    skipped = []
    got = collect_inputs([photos, photos / "odd.png", tmp_path / "missing.png"],
                         on_skip=lambda p, why: skipped.append((p.name, why)))
    names = [p.name for p in got]
    # sorted, non-recursive, image extensions only (case-insensitive), no duplicates,
    # explicitly named (even missing) files kept
    assert names == ["B.JPG", "broken.png", "gray16.png", "odd.png", "rgba.png", "scan.bmp",
                     "scan.tif", "missing.png"]
    # what was left out is reported, with the reason; hidden files silently
    assert skipped == [("nested", "a folder (folders are not searched recursively)"),
                       ("notes.txt", "not an image file (.txt)")]
    write_image(photos / "odd_albedo.png", torch.zeros(3, 4, 4))
    skipped.clear()
    names = [p.name for p in collect_inputs([photos], skip_outputs_in=photos,
                                            on_skip=lambda p, why: skipped.append(p.name))]
    assert "odd_albedo.png" not in names and "odd.png" in names
    assert "odd_albedo.png" in skipped


def test_read_lidar_for_mask_and_resize(tmp_path):
    (tmp_path / "lidar").mkdir()
    lidar = np.zeros((8, 10), np.uint16)
    lidar[::2, ::2] = 65535
    cv2.imwrite(str(tmp_path / "lidar" / "a.png"), lidar)
    intensity, m = read_lidar_for("a", tmp_path / "lidar", (8, 10), (8, 10))
    assert intensity.shape == m.shape == (1, 8, 10)
    assert torch.equal(m, (intensity > 0).float()) and float(m.mean()) == pytest.approx(20 / 80)
    # an explicit mask in <lidar>/../mask wins
    (tmp_path / "mask").mkdir()
    cv2.imwrite(str(tmp_path / "mask" / "a.png"), np.full((8, 10), 255, np.uint8))
    _, m = read_lidar_for("a", tmp_path / "lidar", (8, 10), (4, 5))
    assert m.shape == (1, 4, 5) and bool(m.all())
    with pytest.raises(DatasetError, match="no LiDAR intensity for 'b'"):
        read_lidar_for("b", tmp_path / "lidar", (8, 10), (8, 10))
    with pytest.raises(DatasetError, match="8x10 but the image is 9x10"):
        read_lidar_for("a", tmp_path / "lidar", (9, 10), (9, 10))
