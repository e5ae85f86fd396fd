"""Unpaired domains: plain folders and FSVG's layout (shade = final / albedo)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from liet.data import DatasetError, DomainDataset, FSVGDataset, TrainTransform, domain_dataset
from liet.data.io import write_image


def _webp(path, rgb: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    ok = cv2.imwrite(
        str(path), np.ascontiguousarray(rgb[:, :, ::-1]), [cv2.IMWRITE_WEBP_QUALITY, 101]
    )
    assert ok


def test_domain_folder_mixed_extensions_and_sizes(tmp_path):
    folder = tmp_path / "albedo"
    write_image(folder / "a.png", np.full((10, 12, 3), 0.5))
    cv2.imwrite(str(folder / "b.jpg"), np.zeros((20, 16, 3), np.uint8))
    _webp(folder / "c.webp", np.full((8, 8, 3), 255, np.uint8))
    (folder / "notes.txt").write_text("ignored")
    ds = DomainDataset(folder)
    assert ds.names == ["a", "b", "c"]
    assert ds[1]["image"].shape == (3, 20, 16) and ds[1]["name"] == "b"
    ds_t = DomainDataset(folder, transform=TrainTransform(crop=8))
    assert all(ds_t[i]["image"].shape == (3, 8, 8) for i in range(3))


def test_domain_folder_errors(tmp_path):
    with pytest.raises(DatasetError, match="not found"):
        DomainDataset(tmp_path / "none")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="no images"):
        DomainDataset(tmp_path / "empty")


def _fsvg(root, ids=("00001", "00002")):
    for k, i in enumerate(ids):
        final = np.full((6, 8, 3), 100 + k, np.uint8)
        albedo = np.full((6, 8, 3), 200, np.uint8)
        albedo[0, 0] = 0  # exercises the floor
        _webp(root / "gta_train" / f"{i}_final.webp", final)
        _webp(root / "gta_train" / f"{i}_albedo.webp", albedo)
    return root


def test_fsvg_albedo_and_shade(tmp_path):
    root = _fsvg(tmp_path / "fsvg")
    alb = FSVGDataset(root, "albedo")
    assert alb.names == ["00001", "00002"]
    assert torch.allclose(alb[0]["image"][:, 1, 1], torch.tensor(200 / 255), atol=1e-6)
    shade = FSVGDataset(root, "shade")
    s = shade[0]["image"]
    assert torch.allclose(s[:, 1, 1], torch.tensor(100 / 200), atol=1e-5)
    assert s[:, 0, 0].max() == 1.0  # final / floor, clipped to [0, 1]
    assert 0 <= s.min() and s.max() <= 1


def test_fsvg_list_files(tmp_path):
    root = _fsvg(tmp_path / "fsvg")
    (root / "gt_sets").mkdir()
    (root / "gt_sets" / "gta_train.txt").write_text("gta_train/00002_final.webp\n00001\n")
    assert FSVGDataset(root, "shade").names == ["00002", "00001"]
    (root / "gt_sets" / "gta_train.txt").write_text("00003\n")
    with pytest.raises(DatasetError, match="00003"):
        FSVGDataset(root, "albedo")
    (root / "gt_sets" / "gta_train.txt").write_text("\n")
    with pytest.raises(DatasetError, match="empty split"):
        FSVGDataset(root, "albedo")
    with pytest.raises(DatasetError, match="gta_test"):
        FSVGDataset(root, "albedo", split="test")
    with pytest.raises(ValueError, match="domain"):
        FSVGDataset(root, "lidar")


def test_domain_dataset_dispatch(tmp_path):
    fsvg = _fsvg(tmp_path / "fsvg")
    assert isinstance(domain_dataset(fsvg, "shade"), FSVGDataset)
    plain = tmp_path / "plain"
    write_image(plain / "shade" / "s.png", np.zeros((4, 4, 3)))
    assert domain_dataset(plain, "shade").folder == plain / "shade"
    paired = tmp_path / "paired"  # a paired dataset: its own shade/ is ground truth
    write_image(paired / "shade" / "gt.png", np.zeros((4, 4, 3)))
    write_image(paired / "domains" / "shade" / "d.png", np.zeros((4, 4, 3)))
    assert domain_dataset(paired, "shade").names == ["d"]
    with pytest.raises(DatasetError, match="no albedo samples"):
        domain_dataset(plain, "albedo")
