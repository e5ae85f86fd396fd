"""The embedded synthetic dataset: physics of the scenes and of the LiDAR sensor modes,
the 905 nm table, judgments, determinism, caching, the ``liet synth`` command."""

from __future__ import annotations

import csv
import json
import multiprocessing as mp
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from liet.data import DatasetError, PairedDataset, compensate_intensity, domain_dataset, read_mask
from liet.data.io import read_lidar
from liet.data.synthetic import (
    GENERATOR_VERSION,
    KINDS,
    LIDAR_MODES,
    NIR_CLASSES,
    LidarConfig,
    SyntheticConfig,
    default_dataset_root,
    ensure_synthetic_dataset,
    generate_synthetic_dataset,
    paint_class,
    read_stamp,
    render_scene,
    render_synthetic_scene,
)
from liet.data.synthetic.generate import _rng
from liet.data.synthetic.scene import sample_scene

from .conftest import SMALL

TINY = {"n_train": 2, "n_test": 1, "n_domain": 1, "height": 48, "width": 64, "seed": 3}
KIND = {k: i for i, k in enumerate(KINDS)}


def _u8(path: Path) -> np.ndarray:
    return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)


@pytest.fixture(scope="module")
def renders():
    """In-memory renders of 20 scenes at 60 x 80 (with the sky and material maps)."""
    return [render_synthetic_scene(i, seed=11, height=60, width=80)[0] for i in range(20)]


@pytest.fixture(scope="module")
def mode_renders():
    """The same 12 scenes at 60 x 80 rendered in every LiDAR mode: {mode: [Render]}."""
    return {
        mode: [
            render_synthetic_scene(i, seed=11, height=60, width=80, lidar=mode)[0]
            for i in range(12)
        ]
        for mode in LIDAR_MODES
    }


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
        # the raw intensity with its range and incidence falloff undone
        comp = compensate_intensity(r.lidar, r.depth, m, r.cos_incidence, min_cos=0.05)
        road = m & (r.kind == KIND["asphalt"]) & (r.cos_incidence >= 0.05) & (r.lidar < 1)
        lid_in += comp[road & r.shadow].tolist()
        lid_out += comp[road & r.lit].tolist()
    ratio = np.mean(lid_in) / np.mean(lid_out)
    assert 0.8 < ratio < 1.25, ratio  # the image ratio is < 0.6 (test above)


def _kind_means(rs, kinds):
    return {
        k: np.concatenate([r.lidar[r.lidar_mask & (r.kind == KIND[k])] for r in rs]).mean()
        for k in kinds
    }


def test_reflectivity_orders_materials_by_their_905nm_reflectance(mode_renders):
    # near-infrared: vegetation and paint bright, asphalt dark, glass low
    mean = _kind_means(mode_renders["reflectivity"], ("asphalt", "paint_white", "foliage", "glass"))
    assert mean["foliage"] > 2 * mean["asphalt"] and mean["paint_white"] > 2 * mean["asphalt"]
    assert mean["glass"] < mean["asphalt"] * 1.2
    # and not by their visible gray level: foliage is darker than asphalt's double in the
    # visible (ideal sensor) but brighter than paint's half at 905 nm
    ideal = _kind_means(mode_renders["ideal"], ("asphalt", "paint_white", "foliage"))
    assert ideal["foliage"] < 2 * ideal["asphalt"] and mean["foliage"] > 0.5 * mean["paint_white"]


def test_lidar_modes_share_everything_but_the_lidar_values(mode_renders):
    ideal, refl, inten = (mode_renders[m] for m in ("ideal", "reflectivity", "intensity"))
    for a, b, c in zip(ideal, refl, inten):
        for f in (
            "image",
            "albedo",
            "shade",
            "shadow",
            "lit",
            "sky",
            "material",
            "depth",
            "lidar_mask",
        ):
            assert np.array_equal(getattr(a, f), getattr(b, f)), f
            assert np.array_equal(getattr(a, f), getattr(c, f)), f
        assert not np.array_equal(a.lidar, b.lidar) and not np.array_equal(b.lidar, c.lidar)


def test_ideal_lidar_is_the_gray_linear_albedo_at_the_points(mode_renders):
    for r in mode_renders["ideal"]:
        m = r.lidar_mask
        assert np.array_equal(r.lidar[m], r.albedo.mean(2)[m]) and np.all(r.lidar[~m] == 0)


def test_lidar_sees_no_cast_shadows_in_any_mode():
    scene = sample_scene(_rng(5, "train", 0), 60, 80)
    for mode in LIDAR_MODES:
        cfg = LidarConfig(mode=mode)
        lit = render_scene(scene, np.random.default_rng(1), shadows=True, lidar=cfg)
        flat = render_scene(scene, np.random.default_rng(1), shadows=False, lidar=cfg)
        assert lit.shadow.mean() > 0.02 and not flat.shadow.any()  # the shadows changed
        assert not np.array_equal(lit.image, flat.image)
        assert np.array_equal(lit.lidar, flat.lidar), mode  # the LiDAR did not


def test_nir_of_every_material_lies_in_its_measured_class(renders):
    assert all(c.source for c in NIR_CLASSES.values())
    seen = set()
    for i in range(20):
        mats = sample_scene(_rng(11, "train", i), 60, 80).materials
        for kind, alb, nir, cls in zip(mats.kind, mats.albedo, mats.nir, mats.nir_class):
            c = NIR_CLASSES[cls]
            assert c.low <= nir <= c.high, (KINDS[kind], cls, nir)
            gray = float(np.mean(alb))
            if c.ratio is not None and c.low < nir < c.high:  # linked to the visible albedo
                assert c.ratio[0] - 1e-9 <= nir / gray <= c.ratio[1] + 1e-9, (cls, nir, gray)
            seen.add(cls)
    assert {"asphalt", "concrete", "brick", "glass", "foliage", "bark", "metal"} <= seen
    assert {"road_paint_white", "road_paint_yellow"} <= seen
    assert len(seen & {"paint_white", "paint_light", "paint_coloured", "paint_dark"}) >= 3


def test_paint_nir_follows_the_pigment_not_the_gray_level():
    assert paint_class((0.8, 0.8, 0.78)) == "paint_white"
    assert paint_class((0.03, 0.03, 0.03)) == "paint_dark"  # carbon black
    assert paint_class((0.3, 0.3, 0.3)) == "paint_dark"  # a carbon-black grey
    assert paint_class((0.7, 0.5, 0.3)) == "paint_light"
    assert paint_class((0.3, 0.05, 0.05)) == "paint_coloured"  # a deep red
    from liet.data.synthetic import nir_reflectance

    for t in (0.0, 0.5, 0.99):
        black = nir_reflectance("car", (0.03, 0.03, 0.03), t)
        blue = nir_reflectance("car", (0.02, 0.04, 0.16), t)  # darker than black's double
        grey = nir_reflectance("wall", (0.3, 0.3, 0.3), t)
        assert black < 0.05 and blue >= 0.3 > 0.07 * 2  # a coloured paint is NIR-bright
        assert 0.3 <= grey <= 0.3 * 1.15 + 1e-9  # TiO2 + carbon black: flat spectrum
    with pytest.raises(KeyError, match="known"):
        nir_reflectance("marble", (0.5, 0.5, 0.5), 0.5)


def test_small_scene_is_pinned():
    """A scene's draws and image statistics stay put (they pin the draw order of
    sample_scene across refactors; recomputed only when the generator version changes)."""
    scene = sample_scene(_rng(0, "test", 0), 48, 64)
    counts = [len(scene.materials.kind), len(scene.box_lo), len(scene.cyl), len(scene.ell)]
    assert counts + [len(scene.paint_rects), len(scene.paint_tris)] == [41, 35, 24, 18, 7, 3]
    assert scene.camera.position.tolist() == pytest.approx(
        [3.1986382130424107, 1.772684780984676, 0.0], abs=1e-12
    )
    assert scene.sun.tolist() == pytest.approx(
        [-0.35177828869218597, 0.48582159387351337, 0.8001433712348032], abs=1e-12
    )
    r, _ = render_synthetic_scene(0, seed=0, stream="test", height=48, width=64)
    assert float(r.image.mean()) == pytest.approx(0.095381, abs=1e-5)
    assert float(r.albedo.mean()) == pytest.approx(0.237828, abs=1e-5)
    assert float(r.shadow.mean()) == pytest.approx(0.444987, abs=1e-4)
    assert int(r.lidar_mask.sum()) == 264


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
    assert not (synth_root / "judgments" / "extracted.csv").exists()  # NTT-IID's name, not ours
    balanced = _read_csv(synth_root / "judgments" / "balanced.csv")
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
    v = f"synthetic-v{GENERATOR_VERSION}"
    assert default_dataset_root() == tmp_path / ".cache" / "liet" / f"{v}-intensity"
    assert default_dataset_root(lidar="ideal") == tmp_path / ".cache" / "liet" / f"{v}-ideal"
    assert default_dataset_root(SyntheticConfig(lidar="reflectivity")).name == f"{v}-reflectivity"
    monkeypatch.setenv("LIET_DATA_DIR", str(tmp_path / "d"))
    assert default_dataset_root() == tmp_path / "d" / f"{v}-intensity"
    small = default_dataset_root(SyntheticConfig(**TINY))
    assert small.parent == tmp_path / "d" and small != default_dataset_root()
    assert small.name.startswith(f"{v}-intensity-")
    small_ideal = default_dataset_root(SyntheticConfig(**TINY, lidar="ideal"))
    assert small_ideal.name == small.name.replace("-intensity-", "-ideal-")  # same hash
    with pytest.raises(TypeError):
        default_dataset_root(SyntheticConfig(), lidar="ideal")
    with pytest.raises(ValueError, match="valid modes: ideal, reflectivity, intensity"):
        default_dataset_root(lidar="sonar")
    monkeypatch.setenv("LIET_SYNTHETIC_DIR", str(tmp_path / "exact"))
    assert default_dataset_root() == tmp_path / "exact"
    assert default_dataset_root(lidar="ideal") == tmp_path / "exact-ideal"
    assert ensure_synthetic_dataset(progress=False, **TINY).parent == tmp_path
    assert os.path.basename(ensure_synthetic_dataset(progress=False, **TINY)).startswith("exact-")


def test_stamp_records_the_lidar_mode_and_modes_differ_only_in_lidar(tmp_path):
    roots = {}
    for mode in ("ideal", "intensity"):
        roots[mode] = ensure_synthetic_dataset(tmp_path / mode, progress=False, **TINY, lidar=mode)
        stamp = read_stamp(roots[mode])
        assert stamp["params"]["lidar"] == mode and stamp["lidar"]["mode"] == mode
        assert stamp["lidar"]["wavelength_nm"] == 905
    files = {m: _files(r) for m, r in roots.items()}
    # a folder of another mode is regenerated, not reused
    again = ensure_synthetic_dataset(roots["ideal"], progress=False, **TINY, lidar="reflectivity")
    assert again == roots["ideal"] and read_stamp(again)["params"]["lidar"] == "reflectivity"
    files["reflectivity"] = _files(again)
    ideal = files["ideal"]
    for mode in ("reflectivity", "intensity"):
        other = files[mode]
        assert ideal.keys() == other.keys()
        lidar = {k for k in ideal if k.startswith("lidar/")}
        assert lidar and all(ideal[k] != other[k] for k in lidar)
        assert all(ideal[k] == other[k] for k in ideal.keys() - lidar), mode
    # the stored ideal LiDAR is the gray linear albedo, to the 16-bit step
    r, _ = render_synthetic_scene(
        0, seed=TINY["seed"], stream="test", height=48, width=64, lidar="ideal"
    )
    ensure_synthetic_dataset(roots["ideal"], progress=False, **TINY, lidar="ideal")
    stored = read_lidar(roots["ideal"] / "lidar" / "test_000000.png")
    assert np.abs(stored - np.where(r.lidar_mask, r.albedo.mean(2), 0)).max() <= 0.5 / 65535 + 1e-7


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
    ideal = tmp_path / "cli-ideal"
    assert (
        main([*args[:2], str(ideal), *args[3:], "--size", "48x64", "--lidar", "ideal", "--quiet"])
        == 0
    )
    assert read_stamp(ideal)["params"]["lidar"] == "ideal"
    capsys.readouterr()
    assert main(["synth", "--out", str(tmp_path / "no"), "--lidar", "sonar", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'sonar'" in err and "ideal, reflectivity, intensity" in err
    assert not (tmp_path / "no").exists()
    assert (
        main(["prepare-kitti", "--root", str(tmp_path / "none"), "--out", str(tmp_path / "k")]) == 1
    )
