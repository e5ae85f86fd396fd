"""evaluate_model on a tiny paired dataset folder, the table / file writers and the CLI."""

from __future__ import annotations

import csv
import json
import shutil

import cv2
import numpy as np
import pytest
import torch

import liet
from liet.cli import main
from liet.eval import evaluate_model, format_table, list_split, write_csv, write_json
from liet.models.base import DecompositionModel

from ._helpers import derived_rows, write_ntt_csv

H, W = 24, 32
NAMES = ["s0", "s1", "s2"]


def _write_png(path, rgb01):
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.round(np.clip(rgb01, 0, 1) * 255).astype(np.uint8)[..., ::-1])


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("paired")
    rng = np.random.default_rng(0)
    rows_all, rows_sampled = [], []
    for i, name in enumerate(NAMES):
        gray = np.repeat(np.repeat(rng.choice([0.2, 0.35, 0.6, 0.9], (3, 4)), 8, 0), 8, 1)
        albedo = gray[..., None] * np.ones(3)
        shadow = np.zeros((H, W), bool)
        shadow[4:20, 6 + i : 22 + i] = True
        shade = np.where(shadow, 0.35, 0.95)[..., None] * np.ones(3)
        _write_png(root / "image" / f"{name}.png", albedo * shade)
        _write_png(root / "albedo" / f"{name}.png", albedo)
        _write_png(root / "shade" / f"{name}.png", shade)
        (root / "shadow").mkdir(exist_ok=True)
        cv2.imwrite(str(root / "shadow" / f"{name}.png"), shadow.astype(np.uint8) * 255)
        lidar = (gray * 65535 * (rng.random((H, W)) > 0.5)).astype(np.uint16)
        (root / "lidar").mkdir(exist_ok=True)
        cv2.imwrite(str(root / "lidar" / f"{name}.png"), lidar)
        stored = np.round(gray * 255) / 255
        rows = derived_rows(stored, name, rng, 60)
        rows_all += rows
        rows_sampled += rows[::3]
    (root / "judgments").mkdir()
    write_ntt_csv(root / "judgments" / "all.csv", rows_all)
    write_ntt_csv(root / "judgments" / "extracted.csv", rows_sampled)
    (root / "splits").mkdir()
    (root / "splits" / "train.txt").write_text("s0\n")
    (root / "splits" / "test.txt").write_text("s1\ns2\n")
    return root


def test_list_split(dataset, tmp_path):
    assert list_split(dataset, "test") == ["s1", "s2"]
    assert list_split(dataset, None) == NAMES
    with pytest.raises(FileNotFoundError):
        list_split(dataset, "val")
    (tmp_path / "image").mkdir()
    _write_png(tmp_path / "image" / "x.png", np.zeros((2, 2, 3)))
    assert list_split(tmp_path, "test") == ["x"]  # no splits/ folder: every image


def test_baselines_on_folder(dataset):
    r_s = evaluate_model(liet.create_model("baseline_s"), dataset)
    r_r = evaluate_model(liet.create_model("baseline_r"), dataset, batch_size=2)
    for r in (r_s, r_r):
        for key in (
            "whdr",
            "whdr_per_image",
            "whdr_e",
            "whdr_non_e",
            "precision",
            "recall",
            "f_score",
            "whdr_shadow_edge",
        ):
            assert f"all/{key}" in r and f"balanced/{key}" in r
        assert r["all/missing"] == 0  # s0 (train) is not held against the test split
        assert r["n_scored_images"] == 2 and r["n_dense_images"] == 2
    assert r_s["all/recall"] == pytest.approx(1 / 3)
    assert r_s["shadow_leakage"] == pytest.approx(1.0)  # a constant albedo holds no shadow
    assert r_r["shadow_leakage"] == pytest.approx(0.35 / 0.95, abs=0.02)  # the image's darkness

    # the folder's own ground truth scores WHDR 0 through a model that returns it
    class Oracle(DecompositionModel):
        def _decompose(self, image, lidar, mask):
            names = self.queue[: image.shape[0]]
            del self.queue[: image.shape[0]]
            a = [
                torch.from_numpy(
                    cv2.imread(str(dataset / "albedo" / f"{n}.png"))[..., ::-1] / 255.0
                )
                for n in names
            ]
            a = torch.stack(a).permute(0, 3, 1, 2).to(image.dtype)
            return a, image / a.clamp_min(1e-3)

    oracle = Oracle()
    oracle.queue = ["s1", "s2"]
    r_o = evaluate_model(oracle, dataset)
    assert r_o["all/whdr"] == 0.0 and r_o["balanced/whdr"] == 0.0
    assert r_o["si_mse_albedo"] == pytest.approx(0.0, abs=1e-12)


def test_lidar_model_gets_lidar_and_mask(dataset):
    calls = []

    class LidarModel(DecompositionModel):
        needs_lidar = True

        def _decompose(self, image, lidar, mask):
            calls.append((lidar.shape, bool(((lidar > 0) == (mask > 0)).all())))
            return lidar.expand(-1, 3, -1, -1).clone(), torch.ones_like(image)

    r = evaluate_model(
        LidarModel(),
        dataset,
        split="train",
        judgments=dataset / "judgments" / "all.csv",
        reference_size=None,
    )
    assert calls == [((1, 1, H, W), True)]
    assert "whdr" in r and r["n_images"] == 1 and r["missing"] == 0


def test_format_table_and_writers(tmp_path):
    results = {
        "retinex": {
            "all/whdr": 0.187,
            "all/f_score": 0.469,
            "balanced/whdr": 0.452,
            "x": "s",
            "missing_images": [],
        },
        "baseline_s": {"all/whdr": 0.185, "balanced/whdr": float("nan"), "si_mse_albedo": 0.01},
    }
    table = format_table(results)
    lines = table.splitlines()
    assert lines[0].split() == ["model", "balanced/whdr", "all/f_score", "all/whdr", "si_mse_albedo"]
    assert lines[2].split() == ["retinex", "0.4520", "0.4690", "0.1870", "-"]
    assert lines[3].split() == ["baseline_s", "nan", "-", "0.1850", "0.0100"]
    assert format_table(results, columns=["all/whdr"], digits=2).splitlines()[2].split() == [
        "retinex",
        "0.19",
    ]
    write_json(results, tmp_path / "r.json")
    back = json.loads((tmp_path / "r.json").read_text())
    assert back["baseline_s"]["balanced/whdr"] is None and back["retinex"]["all/whdr"] == 0.187
    write_csv(results, tmp_path / "r.csv")
    rows = list(csv.reader(open(tmp_path / "r.csv")))
    assert rows[0] == ["model", "all/whdr", "all/f_score", "balanced/whdr", "si_mse_albedo"]
    assert rows[2][0] == "baseline_s" and rows[2][2] == ""


def test_cli(dataset, tmp_path, capsys):
    out_json, out_csv = tmp_path / "r.json", tmp_path / "r.csv"
    rc = main(
        [
            "eval",
            "--model",
            "baseline_s",
            "retinex",
            "--data",
            str(dataset),
            "--json",
            str(out_json),
            "--csv",
            str(out_csv),
        ]
    )
    assert rc == 0
    table = capsys.readouterr().out
    assert "baseline_s" in table and "retinex" in table and "all/whdr" in table
    results = json.loads(out_json.read_text())
    assert set(results) == {"baseline_s", "retinex"}
    assert results["baseline_s"]["all/recall"] == pytest.approx(1 / 3)
    assert out_csv.read_text().startswith("model,")

    ckpt = tmp_path / "retinex.safetensors"
    liet.save_model(liet.create_model("retinex", threshold=0.2), ckpt)
    rc = main(
        [
            "eval",
            "--checkpoint",
            str(ckpt),
            "--data",
            str(dataset),
            "--split",
            "train",
            "--json",
            str(out_json),
        ]
    )
    assert rc == 0
    (row,) = json.loads(out_json.read_text())
    assert row.startswith("retinex")
    assert main(["eval", "--model", "no_such_model", "--data", str(dataset)]) == 2
    assert "no_such_model" in capsys.readouterr().err


def test_leakage_by_image_finds_the_image_that_decides_the_pool(dataset):
    """benchmarks/leakage_by_image.py: the images' terms sum to the evaluator's pooled
    leakage, and an albedo crushed to black outside the shadow in one image (a vanishing
    denominator) is the image it names first."""
    from benchmarks.leakage_by_image import leakage_by_image, pooled, report

    shadows = {n: cv2.imread(str(dataset / "shadow" / f"{n}.png"), cv2.IMREAD_GRAYSCALE) > 0
               for n in NAMES}

    class BlackWhereLit(DecompositionModel):
        """The input as albedo, except image s1's lit pixels, set to black."""

        def _decompose(self, image, lidar, mask):
            name = self.queue.pop(0)
            albedo = image.clone()
            if name == "s1":
                albedo[..., ~torch.from_numpy(shadows[name])] = 0.0
            return albedo, torch.ones_like(image)

    model = BlackWhereLit()
    model.queue = ["s1", "s2"]
    total, images = leakage_by_image(model, dataset)
    assert [i.name for i in images] == ["s1", "s2"]  # largest numerator first
    assert total == pytest.approx(pooled(images), rel=1e-12)
    assert images[0].ratio > 1e6 and images[0].dark_share > 0.3  # 0 / 0 floored at 1e-10
    assert images[1].ratio == pytest.approx(0.35 / 0.95, abs=0.02)  # the image's darkness
    assert pooled(images[1:]) == pytest.approx(images[1].ratio)
    text = report(total, images, top=1)
    assert "without the image contributing most (s1)" in text and "| s2 |" not in text


def test_leakage_by_image_cli(dataset, tmp_path, capsys):
    """The script scores a checkpoint file; a split without dense ground truth is an error."""
    from benchmarks.leakage_by_image import main

    path = tmp_path / "baseline_r.safetensors"
    liet.save_model(liet.create_model("baseline_r"), path)
    assert main([str(path), str(dataset), "--top", "2"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("pooled shadow leakage: 0.3") and "| s1 |" in out and "| s2 |" in out
    bare = tmp_path / "bare"
    for sub in ("image", "judgments", "splits"):
        shutil.copytree(dataset / sub, bare / sub)
    assert main([str(path), str(bare)]) == 1
    assert "no image of split 'test' has albedo/ and shadow/ ground truth" in capsys.readouterr().err
