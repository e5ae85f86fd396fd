"""benchmarks/reproduce.py (the paper-comparison study driver): its entries and its tables.

Training and scoring are what the recipe and eval tests cover; here: every study entry
is a valid, effective change of its method's quick preset, and the tables render.
"""

from __future__ import annotations

import math

import pytest

from benchmarks import reproduce as REPRODUCE
from liet.train.config import config_to_dict
from liet.train.methods import get_method


def _config(recipe: str, overrides: list[str]):
    method = get_method(recipe)
    return config_to_dict(method.load_config(method.preset_path("quick"), overrides))


@pytest.mark.parametrize("name", list(REPRODUCE.STUDY))
def test_study_entries_change_their_quick_preset(name):
    recipe, overrides = REPRODUCE.STUDY[name]
    base, variant = _config(recipe, []), _config(recipe, overrides)
    if overrides:
        assert variant != base, f"{name}: {overrides} change nothing"
    else:
        assert name == recipe


def test_the_ablations_switch_what_the_tables_name():
    liet = _config("liet", [])
    assert liet["loss"]["aa"] > 0 and liet["loss"]["smooth"] == 0
    assert liet["loss"]["ilc"] and liet["loss"]["instance_norm"] and liet["loss"]["grayscale"]
    assert _config("usi3d", [])["loss"]["smooth"] > 0
    assert _config("iid_li", [])["loss"]["smooth"] > 0


def test_every_run_gets_the_same_budget_and_resumes(tmp_path):
    cmds = {n: REPRODUCE._train_command(n, tmp_path / n, 123, 4.5, 7, 1, ["x=1"])
            for n in REPRODUCE.STUDY}
    for name, cmd in cmds.items():
        recipe = REPRODUCE.STUDY[name][0]
        assert cmd[1].endswith(f"recipes/{recipe}.py")
        assert cmd[3].endswith(f"{recipe}_quick.yaml")
        for item in ("iters=123", "max_train_minutes=4.5", "seed=7", "threads=1",
                     "resume=auto", f"run_dir={tmp_path / name}", "x=1"):
            assert item in cmd, (name, item)
        assert cmd[-1] == "x=1"
    again = REPRODUCE._train_command("liet_no_aa", tmp_path, 10, 1, 0, 2, ["threads=1", "loss.aa=5"])
    keys = [c.split("=", 1)[0] for c in again[4:]]
    assert len(keys) == len(set(keys)), "recipes reject a key given twice"
    assert "threads=1" in again and "loss.aa=5" in again and "threads=2" not in again


def test_table_marks_missing_values_and_states_the_budget():
    results = {"retinex": {"balanced/whdr": 0.15604, "all/whdr": math.nan},
               "liet": {"sampled/whdr": 0.1, "train": {"steps": 1000, "seconds": 900.0}}}
    text = REPRODUCE.table(results, ["retinex", "liet", "absent"])
    lines = text.splitlines()
    assert len(lines) == 4 and "absent" not in text
    assert "| retinex | 0.156 | – |" in lines[2]
    assert lines[3].startswith("| liet | 0.100 |") and lines[3].endswith("| 1000 it, 15.0 min |")


def test_learning_curves_read_the_runs_evaluations(tmp_path):
    import json

    run = tmp_path / "runs" / "liet"
    run.mkdir(parents=True)
    recs = [{"step": 10, "g/total": 1.0}, {"step": 250, "eval/sampled/whdr": 0.41},
            {"step": 500, "eval/balanced/whdr": 0.3}]  # logged before / after the rename
    (run / "log.jsonl").write_text("\n".join(json.dumps(r) for r in recs) + "\nnot json\n")
    text = REPRODUCE.learning_curves(tmp_path, ["liet", "absent"])
    assert text.splitlines()[0] == "| model | it 250 | it 500 |"
    assert text.splitlines()[2] == "| liet | 0.410 | 0.300 |"
    assert REPRODUCE.learning_curves(tmp_path, ["absent"]) == ""


def test_scores_are_cached_until_the_checkpoint_changes(tiny_data, tmp_path, monkeypatch):
    import json
    import os

    import liet
    import liet.eval

    calls = []
    real = liet.eval.evaluate_model

    def counting(model, root, **kw):
        calls.append(type(model).__name__)
        return real(model, root, **kw)

    monkeypatch.setattr(liet.eval, "evaluate_model", counting)
    run = tmp_path / "runs" / "liet"
    (run / "checkpoints").mkdir(parents=True)
    ckpt = run / "checkpoints" / "model.safetensors"
    liet.save_model(liet.create_model("liet", dim=8, style_dim=4, mlp_dim=16, n_layer=3,
                                      n_res=1, dis_dim=8), ckpt)
    (run / "DONE").write_text(json.dumps({"steps": 3, "seconds": 1.0}))
    first = REPRODUCE.evaluate_all(tmp_path, tiny_data, ["liet"])
    n = len(REPRODUCE.BASELINES) + len(REPRODUCE.DIAGNOSTICS) + 1
    assert len(calls) == n
    assert {"lidar_as_albedo", "liet_lidar_path"} <= set(first)
    assert (run / "eval_test.json").is_file() and first["liet"]["train"]["steps"] == 3
    again = REPRODUCE.evaluate_all(tmp_path, tiny_data, ["liet"])
    assert len(calls) == n, "nothing re-scored"
    assert again["liet"]["all/whdr"] == first["liet"]["all/whdr"]
    os.utime(ckpt, ns=(ckpt.stat().st_atime_ns, ckpt.stat().st_mtime_ns + 10**9))
    REPRODUCE.evaluate_all(tmp_path, tiny_data, ["liet"])
    assert len(calls) == n + 2, "a new checkpoint is re-scored (the model and its LiDAR path)"
