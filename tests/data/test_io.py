"""File readers: conversions that are accepted, files that are rejected (naming the file)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from liet.data import DatasetError, list_files, read_image, read_lidar, read_mask
from liet.data.io import write_lidar


def test_rgb_is_bgr_swapped_and_scaled(tmp_path):
    bgr = np.zeros((4, 5, 3), np.uint8)
    bgr[..., 0] = 255  # blue in OpenCV order
    cv2.imwrite(str(tmp_path / "x.png"), bgr)
    img = read_image(tmp_path / "x.png")
    assert img.shape == (4, 5, 3) and img.dtype == np.float32
    np.testing.assert_array_equal(img[0, 0], [0.0, 0.0, 1.0])


def test_gray_rgba_and_16bit_are_converted(tmp_path):
    cv2.imwrite(str(tmp_path / "g.png"), np.full((3, 4), 51, np.uint8))
    np.testing.assert_allclose(read_image(tmp_path / "g.png"), 0.2, atol=1e-7)
    rgba = np.zeros((3, 4, 4), np.uint8)
    rgba[..., 2] = 255  # red
    rgba[..., 3] = 7  # alpha, dropped
    cv2.imwrite(str(tmp_path / "a.png"), rgba)
    np.testing.assert_array_equal(read_image(tmp_path / "a.png")[0, 0], [1.0, 0.0, 0.0])
    cv2.imwrite(str(tmp_path / "w.png"), np.full((3, 4, 3), 65535, np.uint16))
    np.testing.assert_array_equal(read_image(tmp_path / "w.png"), 1.0)


def test_lidar_png_and_npy(tmp_path):
    x = np.array([[0.0, 0.5], [1.0, 0.25]], np.float32)
    write_lidar(tmp_path / "l.png", x)
    np.testing.assert_allclose(read_lidar(tmp_path / "l.png"), x, atol=1 / 65535)
    np.save(tmp_path / "l.npy", x)
    np.testing.assert_array_equal(read_lidar(tmp_path / "l.npy"), x)
    np.save(tmp_path / "c.npy", x[None].astype(np.float64))
    assert read_lidar(tmp_path / "c.npy").shape == (2, 2)


@pytest.mark.parametrize(
    "writer, message",
    [
        (lambda p: cv2.imwrite(str(p.with_suffix(".png")), np.zeros((3, 3), np.uint8)), "16-bit"),
        (
            lambda p: cv2.imwrite(str(p.with_suffix(".png")), np.zeros((3, 3, 3), np.uint16)),
            "one channel",
        ),
        (lambda p: np.save(p.with_suffix(".npy"), np.array([[0.1, np.nan]], np.float32)), "NaN"),
        (lambda p: np.save(p.with_suffix(".npy"), np.array([[0.1, 1.5]], np.float32)), r"\[0, 1\]"),
        (
            lambda p: np.save(p.with_suffix(".npy"), np.array([[-0.1, 0.5]], np.float32)),
            r"\[0, 1\]",
        ),
        (lambda p: np.save(p.with_suffix(".npy"), np.zeros((2, 2), np.int32)), "floats"),
        (lambda p: np.save(p.with_suffix(".npy"), np.zeros((2, 2, 3), np.float32)), "one channel"),
        (lambda p: p.with_suffix(".png").write_bytes(b"\x89PNG\r\n\x1a\n garbage"), "corrupt"),
        (lambda p: p.with_suffix(".npy").write_bytes(b"not numpy"), "cannot read"),
    ],
)
def test_bad_lidar_files_are_rejected_by_name(tmp_path, writer, message):
    base = tmp_path / "bad"
    writer(base)
    path = next(tmp_path.glob("bad.*"))
    with pytest.raises(DatasetError, match=message) as err:
        read_lidar(path)
    assert str(path) in str(err.value)


def test_missing_and_corrupt_images(tmp_path):
    with pytest.raises(DatasetError, match="not found"):
        read_image(tmp_path / "nope.png")
    (tmp_path / "c.jpg").write_bytes(b"\xff\xd8 truncated")
    with pytest.raises(DatasetError, match="c.jpg"):
        read_image(tmp_path / "c.jpg")


def test_mask_must_be_one_channel_8bit(tmp_path):
    cv2.imwrite(str(tmp_path / "m.png"), np.array([[0, 255]], np.uint8))
    np.testing.assert_array_equal(read_mask(tmp_path / "m.png"), [[False, True]])
    cv2.imwrite(str(tmp_path / "m3.png"), np.zeros((2, 2, 3), np.uint8))
    with pytest.raises(DatasetError, match="one channel"):
        read_mask(tmp_path / "m3.png")
    cv2.imwrite(str(tmp_path / "m16.png"), np.zeros((2, 2), np.uint16))
    with pytest.raises(DatasetError, match="8-bit"):
        read_mask(tmp_path / "m16.png")


def test_list_files_rejects_ambiguous_stems(tmp_path):
    with pytest.raises(DatasetError, match="folder not found"):
        list_files(tmp_path / "none", (".png",))
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((2, 2), np.uint8))
    cv2.imwrite(str(tmp_path / "a.jpg"), np.zeros((2, 2), np.uint8))
    (tmp_path / ".hidden.png").write_bytes(b"")
    with pytest.raises(DatasetError, match="two files named 'a'"):
        list_files(tmp_path, (".png", ".jpg"))
    assert list(list_files(tmp_path, (".png",))) == ["a"]
