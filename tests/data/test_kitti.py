"""KITTI import: projection rules on a hand-made frame; real frames when LIET_KITTI_DIR is set.

KITTI's frames carry a non-commercial licence, so the repository ships none: the tests
build their own frame. ``LIET_KITTI_DIR=/path/to/kitti/training`` (a folder with
``image_2/``, ``velodyne/`` and ``calib/``) adds a check on the first two real frames.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from liet.cli import main
from liet.data import (
    DatasetError,
    PairedDataset,
    prepare_kitti,
    project_velodyne,
    read_kitti_calib,
    read_lidar,
    read_mask,
)
from liet.data.io import write_image

F, CX, CY = 10.0, 8.0, 6.0  # focal length and principal point of the hand-made camera


def _write_calib(path, p2: np.ndarray, r0: np.ndarray, tr: np.ndarray) -> None:
    fmt = lambda m: " ".join(f"{v:.12e}" for v in np.ravel(m))  # noqa: E731
    path.write_text(
        f"P0: {fmt(p2)}\nP2: {fmt(p2)}\nR0_rect: {fmt(r0)}\nTr_velo_to_cam: {fmt(tr)}\n"
        f"Tr_imu_to_velo: {fmt(tr)}\n"
    )


@pytest.fixture
def tiny_kitti(tmp_path):
    """A 12 x 16 frame whose Velodyne frame is the camera frame (identity calibration)."""
    root = tmp_path / "kitti"
    for sub in ("image_2", "velodyne", "calib"):
        (root / sub).mkdir(parents=True)
    write_image(root / "image_2" / "000007.png", np.full((12, 16, 3), 0.5))
    p2 = np.array([[F, 0, CX, 0], [0, F, CY, 0], [0, 0, 1, 0]])
    _write_calib(root / "calib" / "000007.txt", p2, np.eye(3), np.eye(3, 4))
    pts = np.array(
        [
            [0.0, 0.0, 10.0, 0.30],  # -> u = 8, v = 6
            [0.25, -0.25, 5.0, 0.90],  # -> u = 8.5, v = 5.5 -> pixel (5, 8)
            [0.5, -0.5, 10.0, 0.20],  # -> same pixel (5, 8), farther: loses
            [0.0, 0.0, -5.0, 1.00],  # behind the camera: dropped
            [0.0, 0.0, 0.05, 1.00],  # depth 0.05 m <= 0.1 m: dropped
            [10.0, 0.0, 5.0, 1.00],  # u = 28 outside the image: dropped
            [-0.7, -0.5, 1.0, 0.0],  # u = 1, v = 1, reflectance exactly 0: still a return
        ],
        np.float32,
    )
    pts.tofile(root / "velodyne" / "000007.bin")
    return root


def test_calibration_parsing(tiny_kitti):
    calib = read_kitti_calib(tiny_kitti / "calib" / "000007.txt")
    assert calib.P2.shape == (3, 4) and calib.R0_rect.shape == (3, 3)
    np.testing.assert_allclose(calib.velo_to_rect(), np.eye(4))
    bad = tiny_kitti / "calib" / "bad.txt"
    bad.write_text(
        "P2: 1 2 3\nR0_rect: 1 0 0 0 1 0 0 0 1\nTr_velo_to_cam: 0 0 0 0 0 0 0 0 0 0 0 0\n"
    )
    with pytest.raises(DatasetError, match="P2 needs 12 values"):
        read_kitti_calib(bad)
    bad.write_text("P2: " + " ".join(["1"] * 12) + "\n")
    with pytest.raises(DatasetError, match="no R0_rect"):
        read_kitti_calib(bad)


def test_projection_rules(tiny_kitti):
    calib = read_kitti_calib(tiny_kitti / "calib" / "000007.txt")
    pts = np.fromfile(tiny_kitti / "velodyne" / "000007.bin", np.float32).reshape(-1, 4)
    intensity, mask, depth = project_velodyne(pts, calib, (12, 16))
    assert mask.sum() == 3
    assert mask[6, 8] and intensity[6, 8] == pytest.approx(0.30)
    assert (
        mask[5, 8] and intensity[5, 8] == pytest.approx(0.90) and depth[5, 8] == pytest.approx(5.0)
    )
    assert mask[1, 1] and intensity[1, 1] == 0.0
    # the nearest wins whatever the order of the points
    i2, m2, _ = project_velodyne(pts[::-1].copy(), calib, (12, 16))
    np.testing.assert_array_equal(i2, intensity)
    np.testing.assert_array_equal(m2, mask)


def test_prepare_writes_the_paired_layout(tiny_kitti, tmp_path):
    out = tmp_path / "out"
    coverage = prepare_kitti(tiny_kitti, out)
    assert coverage == {"000007": pytest.approx(3 / (12 * 16))}
    assert (out / "splits" / "train.txt").read_text() == "000007\n"
    mask = read_mask(out / "mask" / "000007.png")
    lidar = read_lidar(out / "lidar" / "000007.png")
    assert mask.sum() == 3 and mask[1, 1] and lidar[1, 1] == 0
    assert lidar[5, 8] == pytest.approx(0.9, abs=1 / 65535)
    item = PairedDataset(out)[0]
    assert item["mask"].sum() == 3 and item["name"] == "000007"


def test_prepare_errors(tiny_kitti, tmp_path):
    with pytest.raises(DatasetError, match="no image_2/"):
        prepare_kitti(tmp_path, tmp_path / "o")
    with pytest.raises(DatasetError, match="000009"):
        prepare_kitti(tiny_kitti, tmp_path / "o", ids=["000009"])
    (tiny_kitti / "velodyne" / "000007.bin").write_bytes(b"\x00" * 10)
    with pytest.raises(DatasetError, match="multiple of 16"):
        prepare_kitti(tiny_kitti, tmp_path / "o")


def test_bad_frame_stops_cleanly(tiny_kitti, tmp_path, capsys):
    """A bad frame stops the import: the frames before it are complete and listed in
    splits/train.txt, the bad one leaves nothing, and the CLI says so in one line."""
    for sub, ext in (("image_2", "png"), ("calib", "txt")):
        shutil.copyfile(tiny_kitti / sub / f"000007.{ext}", tiny_kitti / sub / f"000008.{ext}")
    (tiny_kitti / "velodyne" / "000008.bin").write_bytes(b"\x00" * 10)  # truncated scan
    out = tmp_path / "out"
    with pytest.raises(DatasetError, match=r"000008.bin.*stopped at frame 000008; the 1 frame"):
        prepare_kitti(tiny_kitti, out)
    assert (out / "splits" / "train.txt").read_text() == "000007\n"
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert files == ["image/000007.png", "lidar/000007.png", "mask/000007.png",
                     "splits/train.txt"]
    assert PairedDataset(out).check()["items"] == 1  # a complete, readable dataset

    rc = main(["prepare-kitti", "--root", str(tiny_kitti), "--out", str(tmp_path / "o2")])
    err = capsys.readouterr().err
    assert rc == 1 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("liet prepare-kitti: ") and "000008.bin" in err
    assert (tmp_path / "o2" / "splits" / "train.txt").read_text() == "000007\n"

    # the first frame bad: nothing at all is written
    rc = main(["prepare-kitti", "--root", str(tiny_kitti), "--out", str(tmp_path / "o3"),
               "--ids", "000008", "000007"])
    assert rc == 1 and not (tmp_path / "o3").exists()


def test_eval_of_an_import_uses_every_image(tiny_kitti, tmp_path, capsys):
    """prepare-kitti writes splits/train.txt only; liet eval then scores every image."""
    out = tmp_path / "out"
    prepare_kitti(tiny_kitti, out)
    rc = main(["eval", "--model", "baseline_s", "--data", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "nothing to score" in err and "Traceback" not in err
    judged = tmp_path / "j.csv"
    judged.write_text("FileName,Ax,Ay,Bx,By,darker,weight\n000007,2,3,9,12,E,1.0\n")
    rc = main(["eval", "--model", "baseline_s", "--data", str(out), "--judgments", str(judged),
               "--json", str(tmp_path / "r.json")])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert "no " + str(out / "splits" / "test.txt") in captured.err
    assert "evaluated every image" in captured.err
    assert "baseline_s" in captured.out and (tmp_path / "r.json").is_file()


KITTI_DIR = os.environ.get("LIET_KITTI_DIR")


@pytest.mark.skipif(
    not KITTI_DIR,
    reason="optional real-frame check: set LIET_KITTI_DIR to a KITTI object-benchmark folder "
    "(image_2/, velodyne/, calib/)",
)
def test_real_kitti_frames(tmp_path):
    root = Path(KITTI_DIR)
    ids = sorted(p.stem for p in (root / "velodyne").glob("*.bin"))[:2]
    out = tmp_path / "kitti"
    coverage = prepare_kitti(root, out, ids=ids)
    assert sorted(coverage) == ids and len(ids) == 2
    for frame, frac in coverage.items():
        assert 0.02 < frac < 0.08, (frame, frac)  # an HDL-64 scan covers about 4 %
    ds = PairedDataset(out)
    for i in range(len(ds)):
        item = ds[i]
        lidar, mask = item["lidar"], item["mask"]
        assert lidar.shape[1:] == item["image"].shape[1:]
        assert 0 <= lidar.min() and lidar.max() <= 1
        valid = lidar[mask > 0]
        assert 0.1 < valid.mean() < 0.6 and valid.max() > 0.5
        # points fall below the horizon mostly: the top rows have no returns
        assert mask[0, : mask.shape[1] // 10].sum() == 0
