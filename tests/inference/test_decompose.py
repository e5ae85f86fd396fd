"""``liet decompose`` end to end, and the decompose_files API."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

import liet
from liet.cli import main
from liet.inference import decompose_files, write_image

from .conftest import SMALL


def _shape(path) -> tuple[int, ...]:
    arr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert arr is not None, f"{path} was not written"
    assert arr.dtype == np.uint8
    return arr.shape


def test_cli_folder_with_corrupt_file(photos, tmp_path, model_args, capsys):
    out = tmp_path / "out"
    rc = main(["decompose", str(photos), *model_args, "--out", str(out), "--batch-size", "2"])
    err = capsys.readouterr().err
    assert rc == 1
    assert "broken.png" in err and "not a readable image" in err
    assert "1 failed" in err
    # the readable files were all written, at their own size, as 8-bit RGB
    assert _shape(out / "odd_albedo.png") == (37, 50, 3)
    assert _shape(out / "odd_shade.png") == (37, 50, 3)
    assert _shape(out / "rgba_albedo.png") == (40, 44, 3)
    assert _shape(out / "gray16_shade.png") == (36, 36, 3)
    assert not (out / "broken_albedo.png").exists() and not (out / "notes_albedo.png").exists()
    assert not (out / "odd_side.png").exists()


def test_cli_max_side_and_side_by_side(photos, tmp_path, model_args, capsys):
    out = tmp_path / "out"
    rc = main(["decompose", str(photos / "odd.png"), str(photos / "rgba.png"), *model_args,
               "--out", str(out), "--max-side", "20", "--side-by-side"])
    assert rc == 0, capsys.readouterr().err
    assert "decomposed 2 of 2" in capsys.readouterr().out
    assert _shape(out / "odd_albedo.png") == (15, 20, 3)  # 37x50 -> longer side 20
    assert _shape(out / "rgba_shade.png") == (18, 20, 3)  # 40x44 -> 18x20
    assert _shape(out / "odd_side.png") == (15, 60, 3)  # input | albedo | shade
    side = cv2.imread(str(out / "odd_side.png"))[:, :, ::-1]
    albedo = cv2.imread(str(out / "odd_albedo.png"))[:, :, ::-1]
    assert np.array_equal(side[:, 20:40], albedo)


def test_cli_learned_checkpoint_bf16_batches(tmp_path, tiny_liet, capsys):
    inputs, out = tmp_path / "in", tmp_path / "out"
    for name in ("a", "b", "c"):  # one batch of two, then one of one
        write_image(inputs / f"{name}.png", torch.rand(3, 24, 28))
    rc = main(["decompose", str(inputs), "--checkpoint", str(tiny_liet), "--out", str(out),
               "--batch-size", "2", "--precision", "bf16", "--device", "cpu"])
    assert rc == 0, capsys.readouterr().err
    for name in ("a", "b", "c"):
        assert _shape(out / f"{name}_albedo.png") == (24, 28, 3)


def test_cli_random_weights_warning(photos, tmp_path, capsys, monkeypatch):
    build = liet.create_model  # keep the test fast: a tiny "default" liet
    monkeypatch.setattr(liet, "create_model", lambda name, **kw: build(name, **SMALL))
    rc = main(["decompose", str(photos / "odd.png"), "--model", "liet", "--out",
               str(tmp_path / "o"), "--max-side", "32"])
    assert rc == 0
    assert "RANDOM weights" in capsys.readouterr().err


def test_cli_iid_li_needs_lidar(photos, tmp_path, tiny_iid_li, capsys):
    rc = main(["decompose", str(photos / "odd.png"), "--checkpoint", str(tiny_iid_li),
               "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2
    assert "needs LiDAR" in err and "--lidar DIR" in err
    assert not (tmp_path / "o" / "odd_albedo.png").exists()


def test_cli_iid_li_with_lidar(photos, tmp_path, tiny_iid_li, capsys):
    lidar_dir = tmp_path / "scan" / "lidar"
    lidar_dir.mkdir(parents=True)
    rng = np.random.default_rng(0)
    lidar = (rng.random((37, 50)) * 65535).astype(np.uint16)
    lidar[rng.random((37, 50)) < 0.6] = 0  # sparse returns
    cv2.imwrite(str(lidar_dir / "odd.png"), lidar)
    out = tmp_path / "out"
    rc = main(["decompose", str(photos / "odd.png"), str(photos / "rgba.png"), "--checkpoint",
               str(tiny_iid_li), "--lidar", str(lidar_dir), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1  # rgba has no LiDAR map
    assert "no LiDAR intensity for 'rgba'" in err
    assert _shape(out / "odd_albedo.png") == (37, 50, 3)


def test_cli_usage_errors(photos, tmp_path, capsys):
    with pytest.raises(SystemExit):  # --model or --checkpoint is required
        main(["decompose", str(photos), "--out", str(tmp_path)])
    rc = main(["decompose", str(photos), "--model", "no_such_model", "--out", str(tmp_path)])
    assert rc == 2 and "no_such_model" in capsys.readouterr().err
    rc = main(["decompose", str(photos), "--checkpoint", str(tmp_path / "nope.safetensors"),
               "--out", str(tmp_path)])
    assert rc == 2 and "nope.safetensors" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    rc = main(["decompose", str(empty), "--model", "liet", "--out", str(tmp_path / "o")])
    assert rc == 1 and "no input images" in capsys.readouterr().err


def test_api_results_in_input_order(photos, tmp_path):
    write_image(photos / "dup.png", torch.rand(3, 24, 24))
    (photos / "other").mkdir()
    write_image(photos / "other" / "dup.png", torch.rand(3, 24, 24))
    seen = []
    results = decompose_files(
        liet.create_model("liet", **SMALL),
        [photos / "odd.png", photos / "broken.png", photos / "dup.png",
         photos / "other" / "dup.png"],
        tmp_path / "out", batch_size=3, on_result=seen.append,
    )
    assert [r.path.name for r in results] == ["odd.png", "broken.png", "dup.png", "dup.png"]
    assert [r.ok for r in results] == [True, False, True, False]
    assert "would overwrite" in results[3].error
    assert results[0].size == (37, 50) and set(results[0].outputs) == {"albedo", "shade"}
    assert len(seen) == 4


def test_api_model_failure_is_per_file(tmp_path):
    """An image too small for the network fails alone; the batch-mate is retried and kept."""
    model = liet.create_model("liet", **SMALL)
    write_image(tmp_path / "tiny.png", torch.rand(3, 5, 5))
    write_image(tmp_path / "fine.png", torch.rand(3, 32, 32))
    results = decompose_files(model, [tmp_path], tmp_path / "out", batch_size=2)
    by_name = {r.path.name: r for r in results}
    assert by_name["fine.png"].ok
    assert not by_name["tiny.png"].ok and "tiny.png" in by_name["tiny.png"].error
    assert "5x5" in by_name["tiny.png"].error


def test_api_bad_options(tmp_path):
    model = liet.create_model("liet", **SMALL)
    with pytest.raises(ValueError, match="precision"):
        decompose_files(model, [], tmp_path, precision="fp16")
    with pytest.raises(ValueError, match="batch_size"):
        decompose_files(model, [], tmp_path, batch_size=0)
    iid = liet.create_model("iid_li", **SMALL)
    with pytest.raises(ValueError, match="needs LiDAR"):
        decompose_files(iid, [], tmp_path)
