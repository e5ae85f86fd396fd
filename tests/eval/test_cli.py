"""``liet eval``: models and checkpoints in one table, unique rows, and its error paths.

Each error path runs the CLI and checks the one-line message, the exit status and that no
output file is left behind.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

import liet
from liet.cli import main
from liet.data.io import write_image
from liet.eval import EvalBatch, NothingToScoreError, Scorer, evaluate_model
from liet.eval._cli import row_names

from ._helpers import derived_rows, write_ntt_csv

NAMES = ("s0", "s1")


@pytest.fixture
def folder(tmp_path):
    """Two 24 x 32 images with judgments from their (gray) albedo; no splits/ folder."""
    root = tmp_path / "data"
    rng = np.random.default_rng(0)
    rows = []
    for name in NAMES:
        gray = np.repeat(np.repeat(rng.choice([0.2, 0.4, 0.8], (3, 4)), 8, 0), 8, 1)
        write_image(root / "image" / f"{name}.png", gray[..., None] * np.ones(3))
        rows += derived_rows(np.round(gray * 255) / 255, name, rng, 30)
    (root / "judgments").mkdir()
    write_ntt_csv(root / "judgments" / "all.csv", rows)
    return root


def _ckpt(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    liet.save_model(liet.create_model("retinex"), path)
    return path


def _one_line_error(capsys, rc, expected_rc=2):
    out, err = capsys.readouterr()
    assert rc == expected_rc and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    return err


def test_models_and_checkpoints_share_a_table_with_unique_rows(folder, tmp_path, capsys):
    """Every run writes checkpoints/model.safetensors: rows are named by run folder."""
    a = _ckpt(tmp_path / "runs" / "liet-a" / "checkpoints" / "model.safetensors")
    b = _ckpt(tmp_path / "runs" / "liet-b" / "checkpoints" / "model.safetensors")
    c = _ckpt(tmp_path / "old" / "liet-a" / "checkpoints" / "model.safetensors")
    out = tmp_path / "r.json"
    rc = main(["eval", "--model", "baseline_s", "--checkpoint", str(a), str(b), str(c), str(a),
               "--data", str(folder), "--json", str(out)])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    rows = list(json.loads(out.read_text()))
    assert rows == ["baseline_s", "retinex (runs/liet-a)", "retinex (liet-b)",
                    "retinex (old/liet-a)", "retinex (runs/liet-a) #2"]
    assert all(r in captured.out for r in rows)
    # no splits/test.txt: every image is evaluated, and said so
    assert f"no {folder / 'splits' / 'test.txt'}: evaluated every image" in captured.err
    assert json.loads(out.read_text())["baseline_s"]["n_scored_images"] == 2


def test_row_names():
    assert row_names([("checkpoint", "x/retinex.safetensors", "retinex"),
                      ("checkpoint", "y/retinex.safetensors", "retinex")]) == [
        "retinex (x/retinex)", "retinex (y/retinex)"]
    assert row_names([("checkpoint", "runs/r1/checkpoints/step_100.safetensors", "liet"),
                      ("checkpoint", "runs/r1/checkpoints/model.safetensors", "liet")]) == [
        "liet (step_100)", "liet (r1)"]


def test_folder_without_images(folder, tmp_path, capsys):
    shutil.rmtree(folder / "image")
    out = tmp_path / "r.json"
    rc = main(["eval", "--model", "retinex", "--data", str(folder), "--json", str(out)])
    err = _one_line_error(capsys, rc)
    assert err == f"liet eval: --data {folder} has no image/ folder (expected the paired layout " \
                  "of docs/data.md)\n"
    assert not out.exists()


def test_missing_judgments_file_and_split(folder, tmp_path, capsys):
    out = tmp_path / "r.json"
    rc = main(["eval", "--model", "retinex", "--data", str(folder), "--judgments",
               str(tmp_path / "nope.csv"), "--json", str(out)])
    err = _one_line_error(capsys, rc)
    assert err == f"liet eval: --judgments {tmp_path / 'nope.csv'}: no such file\n"
    rc = main(["eval", "--model", "retinex", "--data", str(folder), "--split", "val",
               "--json", str(out)])
    err = _one_line_error(capsys, rc)
    assert f"split file not found: {folder / 'splits' / 'val.txt'}" in err
    assert not out.exists()


def test_nothing_to_score(folder, tmp_path, capsys):
    shutil.rmtree(folder / "judgments")
    out, csv = tmp_path / "r.json", tmp_path / "r.csv"
    rc = main(["eval", "--model", "retinex", "--data", str(folder), "--json", str(out),
               "--csv", str(csv)])
    err = _one_line_error(capsys, rc)
    assert err.startswith(f"liet eval: nothing to score in {folder}: no judgments")
    assert not out.exists() and not csv.exists()
    with pytest.raises(NothingToScoreError):
        evaluate_model(liet.create_model("retinex"), folder)


def test_bad_judgment_coordinates_are_one_line(folder, tmp_path, capsys):
    bad = write_ntt_csv(tmp_path / "bad.csv", [("s0", 200, 3, 1, 1, "A", 1.0)])
    out = tmp_path / "r.json"
    rc = main(["eval", "--model", "retinex", "--data", str(folder), "--judgments", str(bad),
               "--json", str(out)])
    err = _one_line_error(capsys, rc)
    assert "bad.csv, line 2: Ax = 200 is outside the reference image" in err
    assert not out.exists()


def test_at_least_one_model_and_bad_names(folder, capsys):
    rc = main(["eval", "--data", str(folder)])
    assert "give at least one --model NAME or --checkpoint FILE" in _one_line_error(capsys, rc)
    rc = main(["eval", "--model", "retinex", "--checkpoint", "missing.safetensors",
               "--data", str(folder)])
    assert "cannot build checkpoint 'missing.safetensors'" in _one_line_error(capsys, rc)


def test_progress_precision_and_threads(folder, capsys):
    n = torch.get_num_threads()
    rc = main(["eval", "--model", "retinex", "--data", str(folder), "--progress",
               "--precision", "bf16", "--threads", "2"])
    out, err = capsys.readouterr()
    assert rc == 0 and "eval retinex" in err and "2/2" in err  # the tqdm bar, on stderr
    assert torch.get_num_threads() == n


def test_extra_scorers_join_the_result(folder):
    class MeanAlbedo:
        needs_lidar = False

        def __init__(self):
            self.batches: list[EvalBatch] = []

        def add(self, model, batch):
            assert batch.albedo.shape[1:] == batch.image.shape[1:] == (3, 24, 32)
            self.batches.append(batch)

        def result(self):
            return {"mean_albedo": float(torch.cat([b.albedo for b in self.batches]).mean()),
                    "scored": sum(len(b.names) for b in self.batches)}

    scorer = MeanAlbedo()
    assert isinstance(scorer, Scorer)
    r = evaluate_model(liet.create_model("baseline_s"), folder, scorers=[scorer])
    assert r["mean_albedo"] == 1.0 and r["scored"] == 2
    assert r["all/n_images"] == 2

    class Clash(MeanAlbedo):
        def result(self):
            return {"n_scored_images": 0}

    with pytest.raises(ValueError, match="keys already taken: \\['n_scored_images'\\]"):
        evaluate_model(liet.create_model("baseline_s"), folder, scorers=[Clash()])


def test_ctrl_c_is_one_line_and_writes_nothing(folder, tmp_path, capsys, monkeypatch):
    import liet.eval._cli as eval_cli

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(eval_cli, "evaluate_model", interrupted)
    out = tmp_path / "r.json"
    rc = main(["eval", "--model", "retinex", "--data", str(folder), "--json", str(out)])
    err = _one_line_error(capsys, rc, expected_rc=130)
    assert err == "liet eval: interrupted\n" and not out.exists()
