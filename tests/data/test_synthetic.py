"""The embedded synthetic dataset: physics of the scenes, judgments, determinism, caching."""

from __future__ import annotations

import csv
import json
import multiprocessing as mp
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from liet.data import DatasetError, PairedDataset, domain_dataset, read_mask
from liet.data.synthetic import (
    GENERATOR_VERSION,
    KINDS,
    LidarConfig,
    SyntheticConfig,
    default_dataset_root,
    ensure_synthetic_dataset,
    generate_synthetic_dataset,
    read_stamp,
    render_synthetic_scene,
)

from .conftest import SMALL

TINY = {"n_train": 2, "n_test": 1, "n_domain": 1, "height": 48, "width": 64, "seed": 3}
KIND = {k: i for i, k in enumerate(KINDS)}


def _u8(path: Path) -> np.ndarray:
    return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)


@pytest.fixture(scope="module")
def renders():
    """In-memory renders of 20 scenes at 60 x 80 (with the sky and material maps)."""
    return [render_synthetic_scene(i, seed=11, height=60, width=80)[0] for i in range(20)]


def test_layout_and_stamp(synth_root):
    stamp = read_stamp(synth_root)
    assert stamp["version"] == GENERATOR_VERSION and stamp["params"] == SMALL.to_dict()
    train = PairedDataset(synth_root, "train")
    test = PairedDataset(synth_root, "test")
    assert len(train) == SMALL.n_train and len(test) == SMALL.n_test
    assert test.ground_truth_keys == ("albedo", "shade", "shadow")
    item = test[0]
    assert item["image"].shape == (3, SMALL.height, SMALL.width)
    assert item["mask"].sum() > 0 and item["lidar"].max() <= 1
    for domain in ("albedo", "shade"):
        ds = domain_dataset(synth_root, domain)
        assert len(ds) == SMALL.n_domain and ds.folder == synth_root / "domains" / domain


def test_stored_image_is_stored_albedo_times_stored_shade(synth_root):
    for name in PairedDataset(synth_root, split=None).names:
        img, alb, sh = (
            _u8(synth_root / sub / f"{name}.png").astype(np.float64) / 255
            for sub in ("image", "albedo", "shade")
        )
        # each factor is off by at most half a step, the product by 1.5 steps
        assert np.abs(img - alb * sh).max() <= 1.5 / 255 + 1e-9, name


def test_cast_shadows_are_common_and_strong(renders):
    share = np.mean([r.shadow.mean() for r in renders])
    assert 0.10 <= share <= 0.40, share  # target: 10-35 % of the pixels over a set
    assert sum(r.shadow.mean() > 0.02 for r in renders) >= 0.7 * len(renders)
    inside, outside = [], []
    for r in renders:
        road = r.kind == KIND["asphalt"]
        gray = r.image.mean(2)
        if (road & r.shadow).any() and (road & r.lit).any():
            inside.append(gray[road & r.shadow].mean())
            outside.append(gray[road & r.lit].mean())
        # in a cast shadow only the ambient light is left
        amb = r.shade[r.shadow & road]
        if amb.size:
            assert amb.max() < 0.35
    assert len(inside) >= 8
    assert np.mean(inside) / np.mean(outside) < 0.6


def test_lidar_sees_no_shadows_and_no_sky(renders):
    lid_in, lid_out = [], []
    for r in renders:
        m = r.lidar_mask
        assert not (m & r.sky).any()
        assert r.depth[m].max() <= LidarConfig().max_range
        assert 0.02 < m.mean() < 0.25  # sparse scan lines
        assert np.all(r.lidar[~m] == 0) and np.all(r.lidar[m] > 0)
        road = m & (r.kind == KIND["asphalt"])
        lid_in += r.lidar[road & r.shadow].tolist()
        lid_out += r.lidar[road & r.lit].tolist()
    ratio = np.mean(lid_in) / np.mean(lid_out)
    assert 0.8 < ratio < 1.25, ratio  # the image ratio is < 0.6 (test above)
    # near-infrared: vegetation and paint bright, asphalt dark, glass low
    mean = {}
    for kind in ("asphalt", "paint_white", "foliage", "glass"):
        vals = np.concatenate([r.lidar[r.lidar_mask & (r.kind == KIND[kind])] for r in renders])
        mean[kind] = vals.mean()
    assert mean["foliage"] > 2 * mean["asphalt"] and mean["paint_white"] > 2 * mean["asphalt"]
    assert mean["glass"] < mean["asphalt"] * 1.2


def test_stored_lidar_mask_excludes_the_sky(synth_root):
    for name in PairedDataset(synth_root, "test").names:
        mask = read_mask(synth_root / "mask" / f"{name}.png")
        sky = (_u8(synth_root / "shade" / f"{name}.png") == 255).all(2)  # shade 1: only the sky
        assert sky.any() and not (mask & sky).any()


def _read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows and list(rows[0]) == ["FileName", "Ax", "Ay", "Bx", "By", "darker", "weight"]
    return rows


def _rule(l_a: float, l_b: float, delta: float = 0.10) -> str:
    l_a, l_b = max(l_a, 1e-10), max(l_b, 1e-10)
    return "A" if l_b / l_a > 1 + delta else "B" if l_a / l_b > 1 + delta else "E"


def test_judgments_agree_with_the_ground_truth_albedo(synth_root):
    h, w = SMALL.height, SMALL.width
    gray = {}
    for name in PairedDataset(synth_root, "test").names:
        alb = _u8(synth_root / "albedo" / f"{name}.png").astype(np.float64) / 255
        gray[name] = (alb**2.2).mean(2)  # pure gamma 2.2 -> linear
    rows = _read_csv(synth_root / "judgments" / "all.csv")
    assert len(rows) >= 5 * SMALL.n_test
    for r in rows:
        ax, ay, bx, by = (int(r[k]) for k in ("Ax", "Ay", "Bx", "By"))
        assert 0 <= ax < h and 0 <= bx < h and 0 <= ay < w and 0 <= by < w  # x = row, y = col
        assert 0 < float(r["weight"]) <= 1
        g = gray[r["FileName"]]
        assert _rule(g[ax, ay], g[bx, by]) == r["darker"], r
    labels = [r["darker"] for r in rows]
    assert labels.count("E") / len(labels) > 0.5  # natural: E-heavy
    assert {"A", "B"} <= set(labels)
    balanced = _read_csv(synth_root / "judgments" / "extracted.csv")
    share_e = [r["darker"] for r in balanced].count("E") / len(balanced)
    assert abs(share_e - 1 / 3) < 0.05
    key = lambda r: tuple(r.values())  # noqa: E731
    assert {key(r) for r in balanced} <= {key(r) for r in rows}


def test_judgments_score_zero_whdr_with_liet_eval(synth_root):
    eval_mod = pytest.importorskip("liet.eval")
    judgments = eval_mod.load_judgments(synth_root / "judgments" / "all.csv", reference_size=None)
    for name in judgments.names:
        alb = _u8(synth_root / "albedo" / f"{name}.png")[:, :, ::-1].astype(np.float32) / 255
        assert eval_mod.whdr(alb, judgments[name], encoding="gamma") == 0.0


def test_shadow_pairs_straddle_cast_shadow_edges(synth_root):
    rows = _read_csv(synth_root / "judgments" / "shadow.csv")
    assert len(rows) >= SMALL.n_test
    all_rows = {tuple(r.values()) for r in _read_csv(synth_root / "judgments" / "all.csv")}
    for r in rows:
        assert r["darker"] == "E" and tuple(r.values()) in all_rows
        shadow = read_mask(synth_root / "shadow" / f"{r['FileName']}.png")
        a = shadow[int(r["Ax"]), int(r["Ay"])]
        b = shadow[int(r["Bx"]), int(r["By"])]
        assert a != b


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != "VERSION.json"
    }


def test_deterministic_and_independent_of_count_and_workers(tmp_path):
    cfg = SyntheticConfig(**TINY)
    generate_synthetic_dataset(tmp_path / "a", cfg, workers=1, progress=False)
    generate_synthetic_dataset(tmp_path / "b", cfg, workers=2, progress=False)
    a, b = _files(tmp_path / "a"), _files(tmp_path / "b")
    assert a == b and len(a) > 10
    more = SyntheticConfig(**{**TINY, "n_train": 3})
    generate_synthetic_dataset(tmp_path / "c", more, workers=1, progress=False)
    c = _files(tmp_path / "c")
    assert c["image/train_000001.png"] == a["image/train_000001.png"]
    assert c["lidar/train_000001.png"] == a["lidar/train_000001.png"]
    other = SyntheticConfig(**{**TINY, "seed": 4})
    generate_synthetic_dataset(tmp_path / "d", other, workers=1, progress=False)
    assert _files(tmp_path / "d")["image/train_000000.png"] != a["image/train_000000.png"]


def test_ensure_generates_once_and_regenerates_on_change(tmp_path):
    root = tmp_path / "cache" / "synth"
    assert ensure_synthetic_dataset(root, progress=False, **TINY) == root
    first = read_stamp(root)["created"]
    ensure_synthetic_dataset(root, progress=False, **TINY)
    assert read_stamp(root)["created"] == first  # reused
    ensure_synthetic_dataset(root, progress=False, **{**TINY, "n_test": 2})
    stamp = read_stamp(root)
    assert stamp["created"] > first and stamp["params"]["n_test"] == 2
    assert len(PairedDataset(root, "test")) == 2
    old = json.loads((root / "VERSION.json").read_text())
    old["version"] = GENERATOR_VERSION - 1  # an older generator's cache is replaced
    (root / "VERSION.json").write_text(json.dumps(old))
    ensure_synthetic_dataset(root, progress=False, **{**TINY, "n_test": 2})
    assert read_stamp(root)["version"] == GENERATOR_VERSION
    leftovers = [p.name for p in root.parent.iterdir() if p.name != "synth"]
    assert leftovers == [".synth.lock"]
    with pytest.raises(TypeError):
        ensure_synthetic_dataset(root, progress=False, n_scenes=3)


def test_ensure_never_replaces_foreign_data(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "photo.png").write_bytes(b"x")
    with pytest.raises(DatasetError, match="not a liet synthetic dataset"):
        ensure_synthetic_dataset(tmp_path / "mine", progress=False, **TINY)
    assert (tmp_path / "mine" / "photo.png").read_bytes() == b"x"


def _ensure_in_child(root: str, queue) -> None:
    path = ensure_synthetic_dataset(root, progress=False, **TINY)
    queue.put(read_stamp(path)["created"])


@pytest.mark.skipif("fork" not in mp.get_all_start_methods(), reason="needs fork")
def test_concurrent_callers_share_one_generation(tmp_path):
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    procs = [
        ctx.Process(target=_ensure_in_child, args=(str(tmp_path / "s"), queue)) for _ in range(2)
    ]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert all(p.exitcode == 0 for p in procs)
    created = {queue.get(timeout=5), queue.get(timeout=5)}
    assert len(created) == 1


def test_default_root(monkeypatch, tmp_path):
    for var in ("LIET_SYNTHETIC_DIR", "LIET_DATA_DIR", "XDG_CACHE_HOME"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    assert (
        default_dataset_root() == tmp_path / ".cache" / "liet" / f"synthetic-v{GENERATOR_VERSION}"
    )
    monkeypatch.setenv("LIET_DATA_DIR", str(tmp_path / "d"))
    assert default_dataset_root() == tmp_path / "d" / f"synthetic-v{GENERATOR_VERSION}"
    small = default_dataset_root(SyntheticConfig(**TINY))
    assert small.parent == tmp_path / "d" and small != default_dataset_root()
    monkeypatch.setenv("LIET_SYNTHETIC_DIR", str(tmp_path / "exact"))
    assert default_dataset_root() == tmp_path / "exact"
    assert ensure_synthetic_dataset(progress=False, **TINY).parent == tmp_path
    assert os.path.basename(ensure_synthetic_dataset(progress=False, **TINY)).startswith("exact-")


def test_cli(tmp_path, capsys):
    from liet.cli import main

    out = tmp_path / "cli"
    args = ["synth", "--out", str(out), "--n-train", "1", "--n-test", "1", "--n-domain", "1"]
    assert main([*args, "--size", "48x64", "--seed", "2", "--quiet"]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert read_stamp(out)["params"]["width"] == 64
    assert main(["check-data", "--root", str(out), "--domains", str(out)]) == 0
    (out / "lidar" / "test_000000.png").write_bytes(b"broken")
    assert main(["check-data", "--root", str(out)]) == 1
    assert "test_000000.png" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["synth", "--out", str(out), "--size", "big"])
    assert (
        main(["prepare-kitti", "--root", str(tmp_path / "none"), "--out", str(tmp_path / "k")]) == 1
    )
