"""IID-LI's densifier diagnostics: held-out returns against nearest-kept-return fill."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
import torch
from torch import nn

import liet
from liet.eval.densifier import densifier_diagnostics, densifier_warnings, has_densifier
from tests.train._helpers import TINY_MODEL, tiny_dataset, tiny_overrides, train_tiny

H, W = 32, 48


@pytest.fixture(scope="module")
def blocks(tmp_path_factory):
    """Two images whose LiDAR is piecewise constant in 8 x 8 blocks, observed at 60 % of
    the pixels; ``full/`` keeps each image's complete map (what an oracle densifier gives)."""
    root = tmp_path_factory.mktemp("densify")
    rng = np.random.default_rng(0)
    for sub in ("image", "lidar", "mask", "splits"):
        (root / sub).mkdir()
    full = {}
    for name in ("a", "b"):
        level = np.repeat(np.repeat(rng.uniform(0.1, 0.9, (H // 8, W // 8)), 8, 0), 8, 1)
        mask = rng.random((H, W)) < 0.6
        cv2.imwrite(str(root / "image" / f"{name}.png"), (rng.random((H, W, 3)) * 255).astype(np.uint8))
        cv2.imwrite(str(root / "lidar" / f"{name}.png"),
                    np.round(level * mask * 65535).astype(np.uint16))
        cv2.imwrite(str(root / "mask" / f"{name}.png"), mask.astype(np.uint8) * 255)
        full[name] = np.round(level * 65535) / 65535
    (root / "splits" / "test.txt").write_text("a\nb\n")
    return root, full


class MapDensifier(nn.Module):
    """Returns a fixed map per call (in the split's order): the oracle or its negative."""

    def __init__(self, maps):
        super().__init__()
        self.maps = maps
        self.calls = 0

    def forward(self, lidar, mask, image):
        out = torch.from_numpy(self.maps[self.calls % len(self.maps)]).float()[None, None]
        self.calls += 1
        return out


def _iid_li(maps=None):
    model = liet.create_model("iid_li", **TINY_MODEL)
    if maps is not None:
        model.densifier = MapDensifier(maps)
    return model


def test_an_oracle_densifier_beats_nearest_fill_and_an_inverted_one_is_warned_about(blocks):
    root, full = blocks
    oracle = densifier_diagnostics(_iid_li([full["a"], full["b"]]), root)
    assert oracle["densifier/mae"] == pytest.approx(0.0, abs=1e-9)
    assert oracle["densifier/corr"] == pytest.approx(1.0, abs=1e-9)
    # nearest fill misses only where the nearest kept return lies in another block
    assert 0 < oracle["densifier/mae_nearest"] < 0.1 and oracle["densifier/corr_nearest"] > 0.8
    assert oracle["densifier/points"] == pytest.approx(0.2 * 0.6 * 2 * H * W, rel=0.25)
    assert densifier_warnings(oracle) == []

    inverted = densifier_diagnostics(_iid_li([1 - full["a"], 1 - full["b"]]), root)
    assert inverted["densifier/corr"] == pytest.approx(-1.0, abs=1e-9)
    # the same held-out returns (seeded per image), so the nearest-fill figures agree
    assert inverted["densifier/mae_nearest"] == oracle["densifier/mae_nearest"]
    (warning,) = densifier_warnings(inverted)
    assert "runs against the LiDAR returns" in warning and "loss.dense_detach=true" in warning
    assert "densifier/corr -1.00" in warning


def test_warnings_follow_the_lidar_path_thresholds():
    near = {"densifier/mae": 0.05, "densifier/mae_nearest": 0.023}
    assert densifier_warnings({**near, "densifier/corr": 0.85}) == []  # follows, misses more
    (w,) = densifier_warnings({**near, "densifier/corr": 0.1})
    assert "hardly follows" in w
    (w,) = densifier_warnings({**near, "densifier/corr": -0.3})
    assert "runs against" in w and "MAE 0.050; nearest-return fill 0.023" in w


def test_a_real_densifier_is_scored_in_eval_mode_and_deterministically(blocks):
    root, _ = blocks
    model = _iid_li()
    model.train()
    first = densifier_diagnostics(model, root, holdout=0.3, seed=5)
    assert model.training  # restored
    assert first == densifier_diagnostics(model, root, holdout=0.3, seed=5)
    assert all(np.isfinite(v) for v in first.values())
    assert first != densifier_diagnostics(model, root, holdout=0.3, seed=6)


def test_bad_calls_name_the_problem(blocks):
    root, _ = blocks
    usi3d = liet.create_model("usi3d", **{k: v for k, v in TINY_MODEL.items() if k != "densifier_width"})
    assert not has_densifier(usi3d) and has_densifier(_iid_li())
    with pytest.raises(ValueError, match="has no densification module"):
        densifier_diagnostics(usi3d, root)
    with pytest.raises(ValueError, match="holdout must be in"):
        densifier_diagnostics(_iid_li(), root, holdout=1.0)
    assert densifier_warnings({"densifier/corr": float("nan"), "densifier/mae_nearest": 0.1}) == []


def test_training_iid_li_logs_the_densifier_figures(tmp_path_factory, tmp_path):
    data = tiny_dataset(tmp_path_factory)
    run = tmp_path / "run"
    records = train_tiny("iid_li", tiny_overrides(data, run, iters=2, eval_every=2, save_every=0), run)
    (evals,) = [r for r in records if "eval/densifier/mae" in r]
    assert evals["step"] == 2 and evals["eval/densifier/points"] > 0
    assert "eval/densifier/mae_nearest" in evals and "eval/densifier/corr" in evals


def test_liet_eval_reports_the_densifier_of_an_iid_li_checkpoint(tmp_path_factory, tmp_path,
                                                                 capsys, monkeypatch):
    import liet.eval._cli as eval_cli
    from liet.cli import main

    monkeypatch.setattr(eval_cli, "densifier_warnings", lambda figures: ["TEST WARNING"])
    data = tiny_dataset(tmp_path_factory)
    ckpt = tmp_path / "iid_li.safetensors"
    liet.save_model(_iid_li(), ckpt)
    out = tmp_path / "r.json"
    assert main(["eval", "--checkpoint", str(ckpt), "--model", "retinex", "--data", str(data),
                 "--device", "cpu", "--json", str(out), "--no-progress"]) == 0
    rows = json.loads(out.read_text())
    iid_li_row = next(v for k, v in rows.items() if "iid_li" in k)
    for key in ("densifier/mae", "densifier/mae_nearest", "densifier/corr"):
        assert key in iid_li_row and key not in rows["retinex"]
    err = capsys.readouterr().err
    assert err.count("warning: TEST WARNING") == 1  # once, for the IID-LI row only


def test_iid_li_trains_with_the_nearest_densifier(tmp_path_factory, tmp_path):
    """The parameter-free control: the run trains, logs its (constant-graph) dense term and
    scores its densifier as nearest fill scores (the same figures)."""
    data = tiny_dataset(tmp_path_factory)
    run = tmp_path / "run"
    over = [o for o in tiny_overrides(data, run, iters=2, eval_every=2, save_every=2)
            if not o.startswith("model.densifier_width=")]
    records = train_tiny("iid_li", [*over, "model.densifier=nearest"], run)
    (evals,) = [r for r in records if "eval/densifier/mae" in r]
    assert evals["eval/densifier/mae"] == pytest.approx(evals["eval/densifier/mae_nearest"], abs=1e-9)
    assert all(math.isfinite(r["g/dense"]) for r in records if "g/dense" in r)
    model = liet.load_model(run / "checkpoints" / "model.safetensors")
    assert model.config["densifier"] == "nearest"


def test_the_nearest_densifier_as_an_albedo_scores_as_nearest_fill(tmp_path_factory, tmp_path, capsys):
    """benchmarks/densified_albedo.py: IID-LI with the nearest densifier densifies exactly as
    nearest-return fill does, so its map used as the albedo gets the fill's figures; the
    U-Net's map gets others."""
    from benchmarks.densified_albedo import densified_albedo_figures, main

    data = tiny_dataset(tmp_path_factory)
    opts = {k: v for k, v in TINY_MODEL.items() if k != "densifier_width"}
    nearest, unet = tmp_path / "nearest.safetensors", tmp_path / "unet.safetensors"
    liet.save_model(liet.create_model("iid_li", densifier="nearest", **opts), nearest)
    liet.save_model(_iid_li(), unet)
    rows = densified_albedo_figures(data, [nearest, unet])
    fill = rows["nearest-return fill"]
    assert math.isfinite(fill["all/whdr"])  # two tiny test scenes: no balanced set
    assert rows[str(nearest)] == pytest.approx(fill, nan_ok=True)
    assert rows[str(unet)] != pytest.approx(fill, nan_ok=True)
    assert set(rows) == {"nearest-return fill", str(nearest), f"{nearest} (model)", str(unet),
                         f"{unet} (model)"}
    main([str(data), str(nearest)])
    out = capsys.readouterr().out
    assert out.startswith("| albedo | balanced/whdr |") and "| nearest-return fill |" in out
