"""PairedDataset: items, splits, masks, ground truth, errors, DataLoader workers and DDP."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader
from torch.utils.data.distributed import DistributedSampler

from liet.cli import main
from liet.data import DatasetError, PairedDataset, TrainTransform, read_split
from liet.data.io import write_image, write_lidar, write_mask

from .conftest import make_paired


def test_items_have_the_documented_shapes_and_ranges(paired_root):
    ds = PairedDataset(paired_root, split=None)
    assert len(ds) == 3 and ds.names == ["a", "b", "c"]
    item = ds[0]
    assert set(item) == {"image", "lidar", "mask", "name"}
    assert item["image"].shape == (3, 24, 32) and item["image"].dtype == torch.float32
    assert item["lidar"].shape == (1, 24, 32) and item["mask"].shape == (1, 24, 32)
    assert 0 <= item["image"].min() and item["image"].max() <= 1
    assert set(item["mask"].unique().tolist()) <= {0.0, 1.0}
    # without a mask folder the mask is lidar > 0
    assert torch.equal(item["mask"], (item["lidar"] > 0).float())
    # the image is the file values / 255, not linearised
    raw = cv2.imread(str(paired_root / "image" / "a.png"))[:, :, ::-1].astype(np.float32) / 255
    np.testing.assert_allclose(item["image"].permute(1, 2, 0).numpy(), raw, atol=1e-7)


def test_mask_file_wins_and_zero_reflectance_stays_valid(tmp_path):
    root = tmp_path / "ds"
    lidar = np.zeros((4, 6))
    lidar[1, 2] = 0.5
    valid = np.zeros((4, 6), bool)
    valid[1, 2] = valid[3, 3] = True  # (3, 3): a return with reflectance exactly 0
    lidar[0, 0] = 0.7  # a value outside the mask is dropped
    write_image(root / "image" / "x.png", np.zeros((4, 6, 3)))
    write_lidar(root / "lidar" / "x.png", lidar)
    write_mask(root / "mask" / "x.png", valid)
    item = PairedDataset(root)[0]
    assert item["mask"][0, 3, 3] == 1 and item["lidar"][0, 3, 3] == 0
    assert item["lidar"][0, 0, 0] == 0 and item["mask"][0, 0, 0] == 0
    assert item["mask"].sum() == 2


def test_npy_lidar_and_ground_truth(tmp_path):
    root = tmp_path / "ds"
    write_image(root / "image" / "x.jpg", np.full((4, 6, 3), 0.5))
    (root / "lidar").mkdir()
    np.save(root / "lidar" / "x.npy", np.full((4, 6), 0.25, np.float32))
    write_image(root / "albedo" / "x.png", np.full((4, 6, 3), 0.6))
    write_image(root / "shade" / "x.png", np.full((4, 6, 3), 0.8))
    write_mask(root / "shadow" / "x.png", np.eye(4, 6, dtype=bool))
    ds = PairedDataset(root)
    assert ds.ground_truth_keys == ("albedo", "shade", "shadow")
    item = ds[0]
    assert torch.allclose(item["lidar"], torch.tensor(0.25))
    assert item["albedo"].shape == (3, 4, 6) and item["shadow"].shape == (1, 4, 6)
    assert item["shadow"].sum() == 4
    assert "albedo" not in PairedDataset(root, ground_truth=False)[0]


def test_splits(paired_root):
    assert PairedDataset(paired_root, "train").names == ["a", "b", "c"]  # no split file: all train
    with pytest.raises(DatasetError, match="split file not found"):
        PairedDataset(paired_root, "test")
    (paired_root / "splits").mkdir()
    (paired_root / "splits" / "train.txt").write_text("c\n# a comment\n\na.png\n")
    (paired_root / "splits" / "test.txt").write_text("b\n")
    assert PairedDataset(paired_root, "train").names == ["c", "a"]
    assert PairedDataset(paired_root, "test").names == ["b"]
    assert read_split(paired_root / "splits" / "test.txt") == ["b"]
    (paired_root / "splits" / "test.txt").write_text("\n# nothing\n")
    with pytest.raises(DatasetError, match="empty split"):
        PairedDataset(paired_root, "test")
    (paired_root / "splits" / "test.txt").write_text("b\nzzz\n")
    with pytest.raises(DatasetError, match="zzz"):
        PairedDataset(paired_root, "test")


def test_layout_errors_name_the_file(tmp_path):
    with pytest.raises(DatasetError, match="not found"):
        PairedDataset(tmp_path / "missing")
    root = make_paired(tmp_path / "ds")
    (root / "lidar" / "b.png").unlink()
    with pytest.raises(DatasetError, match=r"image without a LiDAR map: .*b\.png"):
        PairedDataset(root)
    root = make_paired(tmp_path / "ds2")
    (root / "image" / "c.png").unlink()
    with pytest.raises(DatasetError, match=r"LiDAR map without an image: .*c\.png"):
        PairedDataset(root)
    root = make_paired(tmp_path / "ds3", masks=True)
    (root / "mask" / "a.png").unlink()
    with pytest.raises(DatasetError, match="mask"):
        PairedDataset(root)
    empty = tmp_path / "empty"
    (empty / "image").mkdir(parents=True)
    (empty / "lidar").mkdir()
    with pytest.raises(DatasetError, match="no images"):
        PairedDataset(empty)
    (tmp_path / "nolidar" / "image").mkdir(parents=True)
    with pytest.raises(DatasetError, match="lidar/"):
        PairedDataset(tmp_path / "nolidar")


def test_file_errors_are_raised_on_load_and_by_check(paired_root):
    write_lidar(paired_root / "lidar" / "b.png", np.zeros((10, 10)))
    ds = PairedDataset(paired_root)
    ds[0]
    with pytest.raises(DatasetError, match=r"size mismatch: .*b\.png is 10x10.*24x32"):
        ds[1]
    cv2.imwrite(str(paired_root / "lidar" / "c.png"), np.zeros((24, 32), np.uint8))
    with pytest.raises(DatasetError, match=r"2 problem\(s\)") as err:
        ds.check()
    assert "16-bit" in str(err.value)


def test_check_data_cli_reports_counts_or_problems(paired_root, capsys):
    (paired_root / "judgments").mkdir()
    (paired_root / "judgments" / "extracted.csv").write_text(
        "FileName,Ax,Ay,Bx,By,darker,weight\na,1,2,3,4,E,1.0\nb,1,2,3,4,A,0.5\n")
    rc = main(["check-data", "--root", str(paired_root), "--progress"])
    out, err = capsys.readouterr()
    assert rc == 0
    lines = out.splitlines()
    assert lines[0] == f"no problems in {paired_root}:"
    assert lines[1].startswith("  3 items (split all): image + LiDAR (returns on ")
    assert lines[1].endswith("% of the pixels), ground truth: none")
    assert lines[2] == "  judgments balanced (extracted.csv): 2 on 2 images"
    assert "check ds" in err and "3/3" in err  # the tqdm bar, on stderr
    assert PairedDataset(paired_root).check()["items"] == 3

    write_lidar(paired_root / "lidar" / "b.png", np.zeros((10, 10)))
    rc = main(["check-data", "--root", str(paired_root), "--no-progress"])
    out, err = capsys.readouterr()
    assert rc == 1 and out == "" and "Traceback" not in err
    assert err.startswith("liet check-data: 1 problem(s) in ") and "b.png is 10x10" in err


def test_dataloader_with_workers_and_distributed_sampler(tmp_path):
    root = make_paired(tmp_path / "ds", names=tuple(f"n{i}" for i in range(8)), size=(40, 48))
    ds = PairedDataset(root, transform=TrainTransform(crop=32))
    sampler = DistributedSampler(ds, num_replicas=2, rank=1, shuffle=True, seed=3)
    names = []
    loader = DataLoader(ds, batch_size=2, sampler=sampler, num_workers=2)
    for batch in loader:
        assert batch["image"].shape == (2, 3, 32, 32) and batch["lidar"].shape == (2, 1, 32, 32)
        names += batch["name"]
    assert len(names) == 4 and len(set(names)) == 4
    other = DistributedSampler(ds, num_replicas=2, rank=0, shuffle=True, seed=3)
    assert set(names).isdisjoint({ds.names[i] for i in other})


def test_workers_are_deterministic_for_a_seed(tmp_path):
    root = make_paired(tmp_path / "ds", names=tuple(f"n{i}" for i in range(4)), size=(40, 48))
    ds = PairedDataset(root, transform=TrainTransform(crop=24))

    def run() -> torch.Tensor:
        torch.manual_seed(11)
        loader = DataLoader(ds, batch_size=4, num_workers=2, shuffle=True)
        return next(iter(loader))["image"]

    assert torch.equal(run(), run())
