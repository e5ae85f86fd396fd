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
    with pytest.raises(DatasetError, match="c.jpg.*not a readable image"):
        read_image(tmp_path / "c.jpg")
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(DatasetError, match="empty.png"):
        read_image(tmp_path / "empty.png")
    with pytest.raises(DatasetError, match="not a file"):
        read_image(tmp_path)
    cv2.imwrite(str(tmp_path / "f.tif"), np.zeros((2, 2, 3), np.float32))
    with pytest.raises(DatasetError, match="f.tif.*sample type float32"):
        read_image(tmp_path / "f.tif")


def test_non_ascii_paths(tmp_path):
    folder = tmp_path / "straße 写真"
    folder.mkdir()
    rgb = np.zeros((3, 4, 3), np.uint8)
    rgb[..., 1] = 255
    ok, buf = cv2.imencode(".png", rgb[:, :, ::-1])
    buf.tofile(str(folder / "grün.png"))
    np.testing.assert_array_equal(read_image(folder / "grün.png")[0, 0], [0.0, 1.0, 0.0])


@pytest.mark.parametrize("ext", [".jpg", ".webp"])
def test_exif_orientation_is_applied(tmp_path, ext):
    """A phone photo stored sideways with an orientation tag reads upright, as viewers show it."""
    from PIL import Image

    img = Image.new("RGB", (20, 10), (200, 30, 30))  # stored 20 wide, 10 high
    exif = Image.Exif()
    exif[0x0112] = 6  # orientation: rotate 90 degrees clockwise to display
    img.save(tmp_path / f"rot{ext}", exif=exif.tobytes(), quality=95)
    x = read_image(tmp_path / f"rot{ext}")
    assert x.shape == (20, 10, 3)  # as displayed
    assert float(x[..., 0].mean()) > 0.7 and float(x[..., 1].mean()) < 0.2  # still red (RGB order)


def test_bmp_tif_and_alpha_formats(tmp_path):
    from PIL import Image

    Image.new("RGB", (4, 3), (10, 20, 30)).save(tmp_path / "b.bmp")
    np.testing.assert_allclose(read_image(tmp_path / "b.bmp")[0, 0], np.array([10, 20, 30]) / 255)
    Image.new("I;16", (4, 3), 1000).save(tmp_path / "g.tif")
    np.testing.assert_allclose(read_image(tmp_path / "g.tif"), 1000 / 65535, rtol=1e-6)
    Image.new("LA", (4, 3), (100, 50)).save(tmp_path / "la.png")  # gray + alpha
    np.testing.assert_allclose(read_image(tmp_path / "la.png"), 100 / 255, rtol=1e-6)
    Image.new("RGBA", (4, 3), (10, 20, 30, 40)).save(tmp_path / "a.webp", lossless=True)
    np.testing.assert_allclose(read_image(tmp_path / "a.webp")[0, 0], np.array([10, 20, 30]) / 255)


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
