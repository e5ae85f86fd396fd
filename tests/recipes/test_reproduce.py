"""benchmarks/reproduce.py (the study driver) and its helpers benchmarks/_study_*.py.

Training and scoring themselves are what the recipe and eval tests cover; here: every
study entry is a valid, effective change of its method's quick preset; the expansion into
modes x seeds and the run folders; run status (new, resume, done, extend, stale); mean ±
spread, the flatness verdict and the checks on constructed numbers; the tables with runs
missing; the scores' cache; and one end-to-end run of the driver on a tiny dataset.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os

import pytest
import torch
import yaml

from benchmarks import _study_report as REPORT
from benchmarks import _study_runs as RUNS
from benchmarks import _study_scores as SCORES
from benchmarks import reproduce as REPRODUCE
from liet.train.config import config_to_dict
from liet.train.methods import get_method
from tests.train._helpers import TINY_MODEL


def _config(recipe: str, overrides) -> dict:
    method = get_method(recipe)
    return config_to_dict(method.load_config(method.preset_path("quick"), list(overrides)))


# --------------------------------------------------------------------------- entries
@pytest.mark.parametrize("name", list(REPRODUCE.STUDY))
def test_every_entry_is_a_valid_effective_change_of_its_quick_preset(name):
    entry = REPRODUCE.STUDY[name]
    variant = _config(entry.method, entry.overrides)  # ConfigError if a key is wrong
    if entry.base is None:
        assert name == entry.method  # a method as its preset sets it (LIET: as the paper sets it)
        assert entry.overrides == (tuple(REPRODUCE.PAPER_LIDAR_PATH) if name == "liet" else ())
        return
    base = REPRODUCE.STUDY[entry.base]
    assert base.method == entry.method
    assert variant != _config(base.method, base.overrides), f"{name}: changes nothing"
    assert entry.lidar_free == (not REPRODUCE.uses_lidar(entry.method))


def test_the_anchored_settings_are_one_list_shared_by_every_anchored_entry():
    anchored = set(REPRODUCE.ANCHORED)
    assert {"loss.anchor=100", "loss.aa_masked_statistics=true"} <= anchored
    names = [n for n in REPRODUCE.STUDY if n.startswith("liet_anchored")]
    assert len(names) >= 8
    def key(item: str) -> str:
        return item.split("=", 1)[0]

    paper = dict(item.split("=", 1) for item in REPRODUCE.PAPER_LIDAR_PATH)
    for name in names:
        overrides = set(REPRODUCE.STUDY[name].overrides)
        # every anchored entry names both settings, so that it does not follow the preset
        assert {key(o) for o in anchored} <= {key(o) for o in overrides}, name
        changed = {o for o in overrides - anchored if key(o) in {key(a) for a in anchored}}
        if "_without_" in name:  # anchored LIET with exactly one setting as the paper has it
            assert len(changed) == 1 and all(o.split("=", 1)[1] == paper[key(o)] for o in changed), name
        else:  # only an entry named for it changes an anchored setting's value
            named = {"liet_anchored_anchor300": {"loss.anchor"},
                     "liet_anchored_aa_schedule": {"loss.aa_start", "loss.aa_ramp"},
                     "liet_anchored_aa_schedule_paper_nets": {"loss.aa_start", "loss.aa_ramp"},
                     "liet_anchored_aa_schedule_no_in": {"loss.aa_start", "loss.aa_ramp"}}
            assert {key(o) for o in changed} == named.get(name, set()), name
    cfg = _config("liet", REPRODUCE.STUDY["liet_anchored_anchor300"].overrides)
    assert cfg["loss"]["anchor"] == 300 and cfg["loss"]["aa_masked_statistics"] is True
    cfg = _config("liet", REPRODUCE.STUDY["liet_anchored_aa_schedule"].overrides)
    assert (cfg["loss"]["aa_start"], cfg["loss"]["aa_ramp"], cfg["loss"]["anchor"]) == (250, 250, 100)
    assert _config("liet", REPRODUCE.STUDY["liet_anchored_aa_ratio"].overrides)["loss"]["aa_mode"] == "ratio"
    cfg = _config("liet", REPRODUCE.STUDY["liet_anchored_aa_schedule_no_in"].overrides)
    assert (cfg["loss"]["aa_start"], cfg["loss"]["aa_ramp"]) == (250, 250)
    assert cfg["loss"]["instance_norm"] is False and cfg["loss"]["anchor"] == 100
    cfg = _config("liet", REPRODUCE.STUDY["liet_anchored_abs_anchor"].overrides)
    assert cfg["loss"]["anchor_normalize"] is False and cfg["loss"]["lidar_gamma"] == 2.2
    assert cfg["loss"]["anchor"] == 100 and cfg["loss"]["instance_norm"] is True
    cfg = _config("liet", REPRODUCE.STUDY["liet_anchored_no_aa"].overrides)
    assert cfg["loss"]["aa"] == 0 and cfg["loss"]["anchor"] == 100
    assert cfg["loss"]["aa_masked_statistics"] is True
    cfg = _config("liet", REPRODUCE.STUDY["liet_anchored_without_anchor"].overrides)
    assert cfg["loss"]["anchor"] == 0 and cfg["loss"]["aa_masked_statistics"] is True
    assert _config("iid_li", REPRODUCE.STUDY["iid_li_ic_norm"].overrides)["loss"]["ic_normalize"]


def test_paper_liet_entries_train_eq_9_and_the_quick_preset_the_anchored_path():
    """The quick preset takes the measured LiDAR-path settings; "LIET as in the paper" and
    its Table 3 / 4 ablations set them back, so their loss is recipes/configs/liet.yaml's
    (less the VGG term, which needs weights this machine cannot download)."""
    quick = _config("liet", [])["loss"]
    assert (quick["anchor"], quick["aa_masked_statistics"]) == (100, True)
    assert (quick["aa_start"], quick["aa_ramp"]) == (250, 250)
    # the quick preset's LiDAR path is the schedule entry's; anchored LIET has L_AA from the start
    schedule = _config("liet", REPRODUCE.STUDY["liet_anchored_aa_schedule"].overrides)["loss"]
    assert schedule == quick
    anchored = _config("liet", REPRODUCE.STUDY["liet_anchored"].overrides)["loss"]
    assert (anchored["aa_start"], anchored["aa_ramp"]) == (0, 0)
    assert {k for k in quick if quick[k] != anchored[k]} == {"aa_start", "aa_ramp"}
    method = get_method("liet")
    paper = config_to_dict(method.load_config(method.preset_path("paper"), []))["loss"]
    liet = _config("liet", REPRODUCE.STUDY["liet"].overrides)["loss"]
    vgg = {"vgg", "vgg_pretrained"}
    assert {k: v for k, v in liet.items() if k not in vgg} == {
        k: v for k, v in paper.items() if k not in vgg}
    for name, entry in REPRODUCE.STUDY.items():
        if entry.method == "liet" and (entry.base == "liet" or name == "liet") and name != "liet_anchored":
            assert set(REPRODUCE.PAPER_LIDAR_PATH) <= set(entry.overrides), name


def test_the_ablations_switch_what_the_tables_name():
    liet = _config("liet", REPRODUCE.STUDY["liet"].overrides)
    assert liet["loss"]["aa"] > 0 and liet["loss"]["smooth"] == 0 and liet["loss"]["anchor"] == 0
    assert liet["loss"]["ilc"] and liet["loss"]["instance_norm"] and liet["loss"]["grayscale"]
    assert _config("usi3d", [])["loss"]["smooth"] > 0
    assert _config("iid_li", [])["loss"]["smooth"] > 0
    assert REPRODUCE.HEADLINE == ("usi3d", "iid_li", "liet", "liet_anchored",
                                  "liet_anchored_aa_schedule")
    assert all(REPRODUCE.STUDY[n].seeds == 3 for n in REPRODUCE.HEADLINE)
    for name in ("liet_no_aa", "liet_no_in", "liet_no_gray", "liet_no_ilc", "liet_smooth",
                 "usi3d_no_smooth", "iid_li_no_smooth", "iid_li_no_ic"):
        assert REPRODUCE.STUDY[name].group in REPRODUCE.DEFAULT_GROUPS
        assert not REPRODUCE.STUDY[name].headline and REPRODUCE.STUDY[name].seeds is None
    assert "paper_size" not in REPRODUCE.DEFAULT_GROUPS
    assert "paper_nets" not in REPRODUCE.DEFAULT_GROUPS


def test_paper_nets_entries_are_the_papers_networks_at_the_quick_crop():
    paper = _config("usi3d", [])  # the quick preset
    probe = _config("usi3d", REPRODUCE.STUDY["usi3d_paper_nets"].overrides)
    full = _config("usi3d", REPRODUCE.STUDY["usi3d_paper_size"].overrides)
    assert probe["model"] == full["model"] != paper["model"]
    assert probe["model"]["dim"] == 64 and probe["model"]["dis_dim"] == 64
    assert probe["data"]["crop"] == paper["data"]["crop"] == 128 != full["data"]["crop"]
    names = [e.name for e in REPRODUCE.select_entries(None, "paper_nets")]
    assert names == ["usi3d_paper_nets", "iid_li_paper_nets", "liet_paper_nets",
                     "liet_anchored_aa_schedule_paper_nets"]
    quick_liet = _config("liet", REPRODUCE.STUDY["liet_anchored_aa_schedule"].overrides)
    probe_liet = _config("liet", REPRODUCE.STUDY["liet_anchored_aa_schedule_paper_nets"].overrides)
    assert probe_liet["loss"] == quick_liet["loss"]  # the quick preset's LiDAR path, bigger nets


def test_selecting_entries_and_seeds():
    assert [e.name for e in REPRODUCE.select_entries("liet,usi3d", None)] == ["usi3d", "liet"]
    table4 = [e.name for e in REPRODUCE.select_entries(None, "table4")]
    assert table4 == ["liet_no_aa", "liet_no_in", "liet_no_gray", "liet_no_ilc"]
    default = {e.group for e in REPRODUCE.select_entries(None, None)}
    assert default == set(REPRODUCE.DEFAULT_GROUPS)
    with pytest.raises(ValueError, match="unknown study entries"):
        REPRODUCE.select_entries("liet,nope", None)
    with pytest.raises(ValueError, match="unknown groups"):
        REPRODUCE.select_entries(None, "tabel1")
    assert REPRODUCE.parse_seeds(None) is None
    assert REPRODUCE.parse_seeds("3") == [0, 1, 2]
    assert REPRODUCE.parse_seeds("1,2") == [1, 2] and REPRODUCE.parse_seeds("2,") == [2]
    with pytest.raises(ValueError):
        REPRODUCE.parse_seeds("0")
    with pytest.raises(ValueError, match="--ablation-seeds"):
        REPRODUCE.parse_seeds(",", "--ablation-seeds")


# --------------------------------------------------------------------------- runs
def test_modes_and_seeds_expand_into_run_folders_usi3d_once(tmp_path):
    entries = REPRODUCE.select_entries("usi3d,liet,liet_no_aa", None)
    runs = RUNS.plan(entries, tmp_path, ["ideal", "intensity"], ["ideal"], None, 1)
    keys = [r.key for r in runs]
    assert len(keys) == len(set(keys)) == 3 + 3 * 2 + 1
    assert {r.key for r in runs if r.entry.name == "usi3d"} == {
        "usi3d/any/seed0", "usi3d/any/seed1", "usi3d/any/seed2"}
    assert all(r.data_mode == "ideal" for r in runs if r.mode == RUNS.ANY_MODE)
    assert [r.key for r in runs if r.entry.name == "liet_no_aa"] == ["liet_no_aa/ideal/seed0"]
    for r in runs:
        assert r.run_dir == tmp_path / "runs" / r.entry.name / r.mode / f"seed{r.seed}"
    # headline entries and seed 0 first, ablations last
    assert keys[:3] == ["usi3d/any/seed0", "liet/ideal/seed0", "liet/intensity/seed0"]
    assert [r.seed for r in runs[:-1]] == sorted(r.seed for r in runs[:-1])
    assert keys[-1] == "liet_no_aa/ideal/seed0"
    # --seeds replaces the headline count; --ablation-seeds the others'
    runs = RUNS.plan(entries, tmp_path, ["intensity"], ["reflectivity"], [1], 2)
    assert sorted(r.key for r in runs) == [
        "liet/intensity/seed1", "liet_no_aa/reflectivity/seed0",
        "liet_no_aa/reflectivity/seed1", "usi3d/any/seed1"]
    assert next(r for r in runs if r.mode == RUNS.ANY_MODE).data_mode == "intensity"
    # --ablation-seeds also takes the seeds themselves: only those run
    runs = RUNS.plan(entries, tmp_path, ["intensity"], ["ideal"], [0], [2])
    assert [r.key for r in runs if r.entry.name == "liet_no_aa"] == ["liet_no_aa/ideal/seed2"]


def test_the_train_command_sets_budget_seed_data_and_resume(tmp_path):
    entry = REPRODUCE.STUDY["liet_anchored"]
    run = RUNS.Run(entry, "ideal", 2, tmp_path / "r", "ideal")
    cmd = RUNS.train_command(run, 123, 4.5, 1, 30, ["x.y=1", "threads=3", "loss.anchor=5"])
    assert cmd[1].endswith("recipes/liet.py") and cmd[3].endswith("liet_quick.yaml")
    for item in ("iters=123", "max_train_minutes=4.5", "seed=2", "eval_every=30",
                 "resume=auto", f"run_dir={tmp_path / 'r'}", "data.lidar=ideal",
                 "loss.aa_masked_statistics=true", "threads=3", "loss.anchor=5", "x.y=1"):
        assert item in cmd, item
    keys = [c.split("=", 1)[0] for c in cmd[4:]]
    assert len(keys) == len(set(keys)), "recipes reject a key given twice"
    assert "loss.anchor=100" not in cmd and "threads=1" not in cmd
    assert cmd[-1] == "loss.anchor=5"
    given = RUNS.train_command(run, 10, None, 1, 5, [], {"ideal": tmp_path / "data"})
    assert f"data.root={tmp_path / 'data'}" in given and "max_train_minutes=null" in given
    assert not any(c.startswith("data.lidar=") for c in given)


def test_run_status_new_resume_done_extend_stale(tmp_path):
    entry = REPRODUCE.STUDY["liet_no_aa"]
    run = RUNS.Run(entry, "ideal", 0, tmp_path / "run", "ideal")
    extra = ["model.dim=8"]
    assert RUNS.run_status(run, 100, None, extra) == "new"
    (run.run_dir / "checkpoints").mkdir(parents=True)
    (run.run_dir / "checkpoints" / "resume.pt").write_bytes(b"")
    assert RUNS.run_status(run, 100, None, extra) == "resume"
    done = {"steps": 100, "iters": 100, "fingerprint": RUNS.fingerprint(entry, extra)}
    (run.run_dir / "DONE").write_text(json.dumps(done))
    assert RUNS.run_status(run, 100, None, extra) == "done"
    assert RUNS.run_status(run, 100, None, [*extra, "threads=2", "device=cpu"]) == "done"
    assert RUNS.run_status(run, 200, None, extra) == "extend"
    assert RUNS.run_status(run, 100, None, ["model.dim=16"]) == "stale"
    changed = dataclasses.replace(entry, overrides=("loss.aa=0", "loss.anchor=1"))
    assert RUNS.run_status(RUNS.Run(changed, "ideal", 0, run.run_dir, "ideal"), 100, None,
                           extra) == "stale"
    capped = {**done, "steps": 60, "max_train_minutes": 5.0}
    (run.run_dir / "DONE").write_text(json.dumps(capped))
    assert RUNS.run_status(run, 100, 5.0, extra) == "done", "its budget was the time cap"
    assert RUNS.run_status(run, 100, 9.0, extra) == "extend"
    moved = RUNS.set_aside(run)
    assert moved.name.startswith("run.stale-") and (moved / "DONE").is_file()
    assert RUNS.run_status(run, 100, None, extra) == "new"


def test_run_status_compares_the_runs_own_config_with_the_entry_now(tmp_path):
    entry = REPRODUCE.STUDY["liet_no_aa"]
    run = RUNS.Run(entry, "ideal", 0, tmp_path / "run", "ideal")
    extra = ["model.dim=8"]
    run.run_dir.mkdir()
    old = {"steps": 100, "iters": 100, "fingerprint": "0123456789ab"}  # written differently
    (run.run_dir / "DONE").write_text(json.dumps(old))
    assert RUNS.run_status(run, 100, None, extra) == "stale", "no config.yaml: the fingerprint"
    recorded = _config(entry.method, [*entry.overrides, *extra, "iters=100", "seed=0",
                                      "data.lidar=ideal", f"run_dir={run.run_dir}"])

    def record(tree: dict) -> None:
        (run.run_dir / "config.yaml").write_text(yaml.safe_dump(tree))

    record(recorded)
    assert RUNS.recorded_differences(run, extra) == []
    assert RUNS.run_status(run, 100, None, extra) == "done", "the same settings, written out"
    assert RUNS.run_status(run, 100, None, [*extra, "threads=3", "eval_every=7"]) == "done"
    assert RUNS.recorded_differences(run, ["model.dim=16"]) == ["model.dim"]
    assert RUNS.run_status(run, 100, None, ["model.dim=16"]) == "stale"
    # the preset changed under an entry that does not pin the key: seen
    follows = dataclasses.replace(entry, overrides=("loss.aa=0",))
    follows_run = RUNS.Run(follows, "ideal", 0, run.run_dir, "ideal")
    assert {"loss.aa_start", "loss.anchor"} <= set(RUNS.recorded_differences(follows_run, extra))
    assert RUNS.run_status(follows_run, 100, None, extra) == "stale"
    # a key added to the configs since the run: ignored, unless the entry sets it
    newer = json.loads(json.dumps(recorded))
    del newer["loss"]["lidar_gamma"]
    record(newer)
    assert RUNS.run_status(run, 100, None, extra) == "done"
    del newer["loss"]["aa"]  # liet_no_aa sets loss.aa=0
    record(newer)
    assert RUNS.recorded_differences(run, extra) == ["loss.aa"]
    assert RUNS.run_status(run, 100, None, extra) == "stale"


# --------------------------------------------------------------------------- numbers
def test_mean_and_spread_on_constructed_numbers():
    s = REPORT.spread_stats([0.2, 0.3, 0.25, float("nan")])
    assert s["n"] == 3 and math.isclose(s["mean"], 0.25) and math.isclose(s["spread"], 0.05)
    assert math.isclose(s["std"], math.sqrt((0.05**2 * 2) / 3))
    assert REPORT.format_stat(s) == "0.250 ± 0.050"
    assert REPORT.format_stat(REPORT.spread_stats([0.1234])) == "0.123"
    assert REPORT.format_stat(None) == "–" and REPORT.spread_stats([]) is None
    assert REPORT.score({"sampled/whdr": 0.4}, "balanced/whdr") == 0.4
    assert REPORT.score({"all/whdr": "nan"}, "all/whdr") is None


def test_flatness_verdicts_on_constructed_curves():
    steps = [100, 200, 300, 400]
    flat = [dict(zip(steps, v)) for v in ([0.50, 0.30, 0.250, 0.245], [0.55, 0.35, 0.300, 0.305])]
    f = REPORT.flatness(flat)
    assert f["start"] == 300 and f["end"] == 400 and f["n"] == 2
    assert math.isclose(f["delta"], 0.0) and math.isclose(f["spread"], 0.03)
    assert f["verdict"] == "flat"
    moving = [dict(zip(steps, v)) for v in ([0.5, 0.4, 0.30, 0.20], [0.5, 0.4, 0.31, 0.21])]
    m = REPORT.flatness(moving)
    assert math.isclose(m["delta"], -0.10) and m["verdict"] == "still moving"
    assert REPORT.flatness(moving[:1])["verdict"] == "no spread (1 seed)"
    assert REPORT.flatness([{400: 0.2}])["verdict"] == "too few evaluations"
    assert REPORT.flatness([])["verdict"] == "too few evaluations"
    # only the steps every seed evaluated at count
    ragged = [dict(zip(steps, [0.5, 0.4, 0.3, 0.2])), dict(zip(steps[:3], [0.5, 0.4, 0.3]))]
    assert REPORT.flatness(ragged)["end"] == 300


def test_curves_count_only_finished_runs(tmp_path):
    """A seed still training (no ``DONE``) stays out of the seed-mean curves and the flatness
    verdict, as it does out of the results tables: its short curve would cut the steps that
    every seed evaluated at."""
    entry = REPRODUCE.STUDY["iid_li_lidar_gamma"]
    runs = []
    for seed, (steps, done) in enumerate([((250, 500, 750, 1000), True),
                                          ((250, 500, 750, 1000), True), ((250,), False)]):
        run = RUNS.Run(entry, "ideal", seed, tmp_path / f"seed{seed}", "ideal")
        run.run_dir.mkdir()
        (run.run_dir / "log.jsonl").write_text("".join(
            json.dumps({"step": s, "eval/balanced/whdr": 0.5 - s / 10_000 + seed / 100}) + "\n"
            for s in steps))
        if done:
            (run.run_dir / "DONE").write_text(json.dumps({"steps": steps[-1]}))
        runs.append(run)
    curves = REPORT.curves_of(runs, entry.name, "ideal", "balanced/whdr")
    assert [sorted(c) for c in curves] == [[250, 500, 750, 1000]] * 2
    assert REPORT.mean_curve(curves)[250]["n"] == 2
    verdict = REPORT.flatness(curves)
    assert verdict["n"] == 2 and (verdict["start"], verdict["end"]) == (750, 1000)
    (runs[2].run_dir / "DONE").write_text("{}")  # finished: counted
    assert len(REPORT.curves_of(runs, entry.name, "ideal", "balanced/whdr")) == 3


def test_check_verdicts_on_constructed_numbers():
    v = REPORT.check_verdict
    assert v([0.30, 0.32], [0.40, 0.45])["verdict"] == "yes, beyond the seed spread"
    assert v([0.30, 0.42], [0.40, 0.45])["verdict"] == "yes, within the seed spread"
    assert v([0.50, 0.52], [0.40, 0.45])["verdict"] == "no, beyond the seed spread"
    assert v([0.3], [0.367])["verdict"].startswith("yes (one value each")
    assert v([], [0.3])["verdict"] == "missing"
    leak = v([0.95, 1.08], [0.66, 0.70], "closer_to_1")
    assert leak["verdict"] == "yes, beyond the seed spread"
    assert math.isclose(leak["margin"], (0.34 + 0.30) / 2 - (0.05 + 0.08) / 2)


def test_tables_render_with_missing_runs(tmp_path):
    entries = REPRODUCE.select_entries("usi3d,liet_anchored,liet_anchored_no_aa", None)
    runs = RUNS.plan(entries, tmp_path, ["ideal"], ["ideal"], None, 1)
    first = next(r for r in runs if r.entry.name == "liet_anchored" and r.seed == 0)
    scores = {first.key: {"balanced/whdr": 0.25, "balanced/whdr_shadow_edge": 0.30,
                          "shadow_leakage": 0.9, "lidar_path/rank_corr": 0.85,
                          "train": {"steps": 8, "iters": 8, "seconds": 90.0, "device": "cpu",
                                    "threads": 1, "parallel_jobs": 2}}}
    summary = REPORT.summarize(entries, runs, scores, ["ideal"])
    assert summary["ideal"]["liet_anchored"]["n"] == 1
    assert summary["ideal"]["liet_anchored"]["planned"] == 3
    assert summary["ideal"]["usi3d"]["n"] == 0
    baselines = {"ideal": {"retinex": {"balanced/whdr": 0.156,
                                       "balanced/whdr_shadow_edge": 0.367,
                                       "scored_on": "ideal"}}}
    checks = REPORT.run_checks(REPRODUCE.CHECKS, summary, baselines)
    by = {(c["title"], c["metric"]): c for c in checks}
    assert by[("liet_anchored beats Retinex on shadow-edge WHDR", REPRODUCE.SHADOW_EDGE)][
        "verdict"].startswith("yes")
    assert by[("anchored LIET beats USI3D on balanced WHDR", "balanced/whdr")]["verdict"] == "missing"
    assert by[("iid_li beats Retinex on shadow-edge WHDR", REPRODUCE.SHADOW_EDGE)][
        "verdict"].startswith("not in this study")
    md, verdicts = REPORT.render_markdown(
        command="python benchmarks/reproduce.py", modes=["ideal"], entries=entries, runs=runs,
        summary=summary, baselines=baselines, lidar_fill={}, checks=checks,
        lidar_path_entries={"liet_anchored", "liet_anchored_no_aa"})
    rows = {line.split(" | ")[0].strip("| "): line for line in md.splitlines()
            if line.startswith("| ")}
    assert rows["liet_anchored"].startswith("| liet_anchored | 1/3 | 0.250 | – | 0.300 |")
    assert "| 0.85 |" in rows["liet_anchored"] and "8 it, 1.5 min, cpu (1 thr × 2 jobs)" in md
    assert rows["usi3d ²"].startswith("| usi3d ² | 0/3 | – |")
    assert rows["retinex ¹"].startswith("| retinex ¹ | – | 0.156 |")
    assert "half the range" in md and verdicts == []


def test_the_densifier_table_lists_the_entries_with_a_densifier(tmp_path):
    entries = REPRODUCE.select_entries("usi3d,iid_li,iid_li_dense_detach", None)
    runs = RUNS.plan(entries, tmp_path, ["ideal"], ["ideal"], None, 1)
    train = {"steps": 8, "iters": 8, "seconds": 90.0, "device": "cpu", "threads": 1,
             "parallel_jobs": 1}
    figures = {"balanced/whdr": 0.25, "densifier/mae_nearest": 0.023,
               "densifier/corr_nearest": 0.84, "train": train}
    key = {(r.entry.name, r.seed): r.key for r in runs}
    scores = {key[("iid_li", 0)]: {**figures, "densifier/mae": 0.119, "densifier/corr": -0.28},
              key[("iid_li", 1)]: {**figures, "densifier/mae": 0.125, "densifier/corr": -0.38},
              key[("iid_li_dense_detach", 0)]: {**figures, "densifier/mae": 0.03,
                                                "densifier/corr": 0.8},
              key[("usi3d", 0)]: {"balanced/whdr": 0.3, "train": train}}
    summary = REPORT.summarize(entries, runs, scores, ["ideal"])
    md, _ = REPORT.render_markdown(
        command="c", modes=["ideal"], entries=entries, runs=runs, summary=summary,
        baselines={}, lidar_fill={}, checks=[])
    section = md.split("### IID-LI's densification module (`ideal`)")[1].split("##")[0]
    rows = [line for line in section.splitlines() if line.startswith("| ") and "---" not in line]
    assert rows[0].startswith("| entry | n | densifier MAE | nearest-return MAE |")
    assert rows[1] == "| iid_li | 2/3 | 0.122 ± 0.003 | 0.023 ± 0.000 | -0.330 ± 0.050 | 0.840 ± 0.000 |"
    assert rows[2].startswith("| iid_li_dense_detach | 1 | 0.030 | 0.023 | 0.800 |")
    assert len(rows) == 3  # not USI3D, which has no densifier
    del scores[key[("iid_li", 0)]], scores[key[("iid_li", 1)]], scores[key[("iid_li_dense_detach", 0)]]
    summary = REPORT.summarize(entries, runs, scores, ["ideal"])
    md, _ = REPORT.render_markdown(command="c", modes=["ideal"], entries=entries, runs=runs,
                                   summary=summary, baselines={}, lidar_fill={}, checks=[])
    assert "densification module" not in md


def test_scores_are_cached_until_the_checkpoint_changes(tiny_data, tmp_path, monkeypatch):
    import liet

    calls = []
    real = SCORES.score_model

    def counting(model, root, device="cpu"):
        calls.append(type(model).__name__)
        return real(model, root, device)

    monkeypatch.setattr(SCORES, "score_model", counting)
    run = RUNS.Run(REPRODUCE.STUDY["liet"], "ideal", 0, tmp_path / "runs" / "liet", "ideal")
    ckpt = run.run_dir / "checkpoints" / "model.safetensors"
    ckpt.parent.mkdir(parents=True)
    liet.save_model(liet.create_model("liet", **{k: v for k, v in TINY_MODEL.items()
                                                 if k != "densifier_width"}), ckpt)
    (run.run_dir / "DONE").write_text(json.dumps({"steps": 3, "seconds": 1.0}))
    roots = {"ideal": tiny_data}
    digests = {"ideal": {"scenes": SCORES.scene_digest(tiny_data),
                         "lidar": SCORES.lidar_digest(tiny_data)}}
    first = SCORES.score_runs([run], roots, digests)[run.key]
    assert len(calls) == 1
    assert "lidar_path/rank_corr" in first and first["train"]["steps"] == 3
    assert (run.run_dir / "eval_test.json").is_file()
    again = SCORES.score_runs([run], roots, digests)[run.key]
    assert len(calls) == 1, "nothing re-scored"
    assert again["all/whdr"] == first["all/whdr"]
    os.utime(ckpt, ns=(ckpt.stat().st_atime_ns, ckpt.stat().st_mtime_ns + 10**9))
    SCORES.score_runs([run], roots, digests)
    assert len(calls) == 2, "a new checkpoint is re-scored"
    SCORES.score_runs([run], roots, {"ideal": {**digests["ideal"], "lidar": "other"}})
    assert len(calls) == 3, "another dataset is re-scored"


def test_a_cached_score_without_densifier_figures_gets_them_added(tiny_data, tmp_path, monkeypatch):
    """A run scored before the densifier figures existed: they are added to its cache, the
    rest is kept (not re-scored)."""
    import liet

    monkeypatch.setattr(SCORES, "score_model", lambda *a, **k: pytest.fail("re-scored"))
    run = RUNS.Run(REPRODUCE.STUDY["iid_li"], "ideal", 0, tmp_path / "runs" / "iid_li", "ideal")
    ckpt = run.run_dir / "checkpoints" / "model.safetensors"
    ckpt.parent.mkdir(parents=True)
    liet.save_model(liet.create_model("iid_li", **TINY_MODEL), ckpt)
    (run.run_dir / "DONE").write_text(json.dumps({"steps": 3, "seconds": 1.0}))
    digests = {"ideal": {"scenes": SCORES.scene_digest(tiny_data),
                         "lidar": SCORES.lidar_digest(tiny_data)}}
    stamp = {"data": digests["ideal"], "checkpoint": [ckpt.stat().st_size, ckpt.stat().st_mtime_ns]}
    SCORES._store(run.run_dir / "eval_test.json", stamp, {"all/whdr": 0.123})
    scores = SCORES.score_runs([run], {"ideal": tiny_data}, digests)[run.key]
    assert scores["all/whdr"] == 0.123 and 0 <= scores["densifier/mae"] <= 1
    cached = json.loads((run.run_dir / "eval_test.json").read_text())["results"]
    assert cached["densifier/mae"] == scores["densifier/mae"] and cached["all/whdr"] == 0.123


# --------------------------------------------------------------------------- end to end
@pytest.fixture(scope="module")
def judged_data(tmp_path_factory):
    """A tiny dataset (4 train, 2 test scenes) at 96 x 128: large enough for the balanced
    judgments and shadow-edge pairs that the 64 x 80 scenes of tests/train's tiny dataset
    lack, so every figure of the tables and the curves exists."""
    from liet.data import ensure_synthetic_dataset

    root = tmp_path_factory.mktemp("judged") / "ideal"
    return ensure_synthetic_dataset(root, n_train=4, n_test=2, n_domain=4, height=96,
                                    width=128, progress=False, lidar="ideal")


def test_the_driver_trains_scores_and_reports_end_to_end(judged_data, tmp_path, monkeypatch,
                                                         capsys):
    monkeypatch.setenv("OMP_WAIT_POLICY", "PASSIVE")
    out = tmp_path / "study"
    tiny = [f"model.{k}={v}" for k, v in TINY_MODEL.items()]
    argv = ["--out", str(out), "--only", "usi3d,liet_anchored", "--modes", "ideal",
            "--seeds", "2", "--iters", "2", "--eval-every", "1", "--eval-device", "cpu",
            "--dataset", f"ideal={judged_data}", "--curves", str(tmp_path / "curves.png"),
            "--figure", str(tmp_path / "results.png"), "device=cpu", "data.crop=64", *tiny]
    assert REPRODUCE.main(argv) == 0
    keys = ["usi3d/any/seed0", "usi3d/any/seed1", "liet_anchored/ideal/seed0",
            "liet_anchored/ideal/seed1"]
    assert sorted(str(p.relative_to(out / "runs").parent) for p in
                  (out / "runs").glob("*/*/*/DONE")) == sorted(keys)
    for key in keys:
        run_dir = out / "runs" / key
        done = json.loads((run_dir / "DONE").read_text())
        assert done["steps"] == 2 and done["iters"] == 2 and done["threads"] >= 1
        assert done["parallel_jobs"] == 2 and done["sessions"] == 1 and done["device"] == "cpu"
        # the precision as the recipe resolved it (the quick presets say auto), and the CPU
        from liet.runtime import resolve_precision
        assert done["precision"] == resolve_precision("auto", "cpu")
        assert done["machine"]["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
        assert done["seconds"] > 0 and len(done["load_start"]) == 3
        # the recipe's own clock, which a killed driver cannot lose, within the session's time
        assert done["seconds_source"] == "checkpoint"
        assert done["seconds"] <= done["session_seconds"]
        assert done["fingerprint"] == json.loads((run_dir / "STUDY.json").read_text())[
            "fingerprint"]
        scores = json.loads((run_dir / "eval_test.json").read_text())["results"]
        assert "balanced/whdr" in scores and "shadow_leakage" in scores
        assert ("lidar_path/rank_corr" in scores) == key.startswith("liet")
        assert ("densifier/mae" in scores) == key.startswith("iid_li")
        curve = REPORT.read_curve(run_dir)
        assert sorted(curve) == [1, 2] and "balanced/whdr" in curve[2]
    for name in SCORES.BASELINES:
        assert len(list((out / "baselines").glob(f"{name}-*.json"))) == 1
    assert (out / "baselines" / "lidar_fill-ideal.json").is_file()
    result = json.loads((out / "results.json").read_text())
    anchored = result["summary"]["ideal"]["liet_anchored"]
    assert anchored["n"] == 2 and anchored["metrics"]["balanced/whdr"]["n"] == 2
    assert result["summary"]["ideal"]["usi3d"]["mode"] == "any"
    assert {c["verdict"] for c in result["checks"] if c["a"] == "liet_anchored"
            and c["b"] == "usi3d"} - {"missing"}, "the comparison has numbers"
    assert {v["entry"] for v in result["flatness"]} == {"usi3d", "liet_anchored"}
    md = (out / "results.md").read_text()
    assert "## Sensor mode `ideal`" in md and "| liet_anchored | 2 |" in md
    assert f"4 runs (precision: 4 {done['precision']})" in md
    assert "| usi3d ² | 2 |" in md and "## Decisive checks" in md and "Flatness" in md
    assert "x_RL rank correlation with the intensity, seed mean" in md
    png = (tmp_path / "curves.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) < 300_000
    assert (tmp_path / "results.png").stat().st_size < 1_500_000
    # a rerun reuses every run and every cached score
    stamps = {k: (out / "runs" / k / "eval_test.json").stat().st_mtime_ns for k in keys}
    capsys.readouterr()
    threads: list[int] = []  # ... and scores with --threads threads (torch's own left alone)
    monkeypatch.setattr(torch, "set_num_threads", threads.append)
    assert REPRODUCE.main([*argv, "--no-pictures", "--threads", "1"]) == 0
    assert threads == [1]
    printed = capsys.readouterr().out
    assert printed.count("finished before: reusing it") == 4 and "[score]" not in printed
    assert stamps == {k: (out / "runs" / k / "eval_test.json").stat().st_mtime_ns for k in keys}


_FAKE_RECIPE = r"""
import json, pathlib, signal, sys, time
run_dir, how = pathlib.Path(sys.argv[1]), sys.argv[2]
signals = []
signal.signal(signal.SIGINT, lambda s, f: signals.append(s))
(run_dir / "started").write_text("1")
if how == "fail":
    sys.exit(3)
if how == "ok":
    (run_dir / "log.jsonl").write_text(json.dumps({"step": 7}) + "\n")
    sys.exit(0)
while not signals:
    time.sleep(0.02)
time.sleep(0.3)  # a second SIGINT would arrive meanwhile
(run_dir / "signals").write_text(str(len(signals)))
sys.exit(130)
"""


def test_the_queue_records_sessions_failures_and_passes_one_interrupt_on(tmp_path, monkeypatch):
    import sys
    import time

    hows = {"liet": "ok", "liet_no_aa": "fail", "liet_no_in": "wait"}
    runs = [RUNS.Run(REPRODUCE.STUDY[n], "ideal", 0, tmp_path / n, "ideal") for n in hows]
    monkeypatch.setattr(RUNS, "train_command", lambda run, *a, **k: [
        sys.executable, "-c", _FAKE_RECIPE, str(run.run_dir), hows[run.entry.name]])
    real_sleep = time.sleep

    def sleep(seconds):  # the driver's poll: Ctrl-C once the other two runs are reaped
        real_sleep(0.02)
        if (tmp_path / "liet_no_in" / "started").is_file() and all(
                (tmp_path / n / "sessions.jsonl").is_file() for n in ("liet", "liet_no_aa")):
            monkeypatch.setattr(RUNS.time, "sleep", real_sleep)  # once
            raise KeyboardInterrupt

    monkeypatch.setattr(RUNS.time, "sleep", sleep)
    with pytest.raises(KeyboardInterrupt):
        RUNS.train_runs(runs, 7, None, 1, [], jobs=3, threads=1)
    assert (tmp_path / "liet_no_in" / "signals").read_text() == "1", "exactly one SIGINT"
    sessions = {n: [json.loads(x) for x in (tmp_path / n / "sessions.jsonl").read_text().splitlines()]
                for n in hows}
    assert [s["exit"] for s in sessions["liet"]] == [0]
    assert [s["exit"] for s in sessions["liet_no_aa"]] == [3]
    assert [s["exit"] for s in sessions["liet_no_in"]] == [130]
    done = RUNS.read_done(tmp_path / "liet")
    assert done["steps"] == 7 and done["sessions"] == 1 and done["parallel_jobs"] == 3
    assert done["seconds_source"] == "sessions"  # no checkpoint: the sessions' wall time
    assert done["fingerprint"] == RUNS.fingerprint(REPRODUCE.STUDY["liet"], [])
    assert RUNS.read_done(tmp_path / "liet_no_aa") is None
    assert RUNS.read_done(tmp_path / "liet_no_in") is None
    failed = RUNS.train_runs(runs[1:2], 7, None, 1, [], jobs=1, threads=1, poll_seconds=0.05)
    assert failed == runs[1:2]
    assert len((tmp_path / "liet_no_aa" / "sessions.jsonl").read_text().splitlines()) == 2


def test_kitti_frames_go_to_their_own_figure(tmp_path, capsys):
    import numpy as np

    import liet
    from liet.data.io import write_image

    kitti = tmp_path / "kitti"
    for sub in ("image_2", "velodyne", "calib"):
        (kitti / sub).mkdir(parents=True)
    p2 = " ".join(f"{v:.6e}" for v in [50.0, 0, 96, 0, 0, 50.0, 32, 0, 0, 0, 1, 0])
    eye3 = " ".join(f"{v:.1f}" for v in np.eye(3).ravel())
    eye34 = " ".join(f"{v:.1f}" for v in np.eye(3, 4).ravel())
    rng = np.random.default_rng(0)
    for frame in ("000000", "000001", "000002"):
        write_image(kitti / "image_2" / f"{frame}.png", rng.random((64, 192, 3)))
        (kitti / "calib" / f"{frame}.txt").write_text(
            f"P2: {p2}\nR0_rect: {eye3}\nTr_velo_to_cam: {eye34}\n")
        pts = np.column_stack([rng.uniform(-8, 8, 300), rng.uniform(-2, 2, 300),
                               np.full(300, 5.0), rng.random(300)]).astype(np.float32)
        pts.tofile(kitti / "velodyne" / f"{frame}.bin")
    tiny = {k: v for k, v in TINY_MODEL.items() if k != "densifier_width"}
    models = {"usi3d": liet.create_model("usi3d", **tiny), "liet": liet.create_model("liet", **tiny)}
    path = tmp_path / "figures" / "results_kitti.png"
    REPRODUCE._kitti_figure(kitti, None, tmp_path / "study", path, models)
    assert sorted(p.name for p in (tmp_path / "study" / "kitti" / "image").iterdir()) == [
        "000000.png", "000001.png"], "the first two frames"
    import cv2

    picture = cv2.imread(str(path))
    rows = 2 + 2 + 3  # input, LiDAR; usi3d albedo, shade; liet albedo, x_RL, shade
    assert picture.shape[0] == rows * 64 and picture.shape[1] == 130 + 2 * 192
    assert "non-commercial" in capsys.readouterr().out


def test_entries_with_their_own_seed_count_keep_it():
    entries = REPRODUCE.select_entries(None, "paper_size")
    runs = RUNS.plan(entries, REPRODUCE.REPO / "x", ["ideal", "intensity"], ["ideal"], [0, 1], 3)
    assert sorted(r.key for r in runs if r.entry.name == "liet_paper_size") == [
        "liet_paper_size/ideal/seed0", "liet_paper_size/intensity/seed0"]
    assert [r.key for r in runs if r.entry.name == "usi3d_paper_size"] == [
        "usi3d_paper_size/any/seed0"]


def test_learning_curves_read_the_runs_evaluations(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    recs = [{"step": 10, "g/total": 1.0}, {"step": 250, "eval/sampled/whdr": 0.41},
            {"step": 500, "eval/balanced/whdr": 0.35, "eval/lidar_path/aa": 0.07},
            {"step": 500, "eval/balanced/whdr": 0.30}]  # logged again after a resume
    (run / "log.jsonl").write_text("\n".join(json.dumps(r) for r in recs) + "\nnot json\n")
    assert REPORT.read_curve(run) == {250: {"balanced/whdr": 0.41}, 500: {"balanced/whdr": 0.30}}
    assert REPORT.read_curve(run, ["lidar_path/aa"]) == {500: {"lidar_path/aa": 0.07}}
    assert REPORT.read_curve(tmp_path / "absent") == {}
    with open(run / "log.jsonl", "a") as f:  # the file grows: read again
        f.write(json.dumps({"step": 750, "eval/balanced/whdr": 0.28}) + "\n")
    assert sorted(REPORT.read_curve(run)) == [250, 500, 750]


def test_dry_run_lists_the_runs_and_a_stale_run_stops_the_driver(tmp_path, capsys):
    out = tmp_path / "study"
    data = tmp_path / "no-data-needed"
    argv = ["--out", str(out), "--only", "usi3d,liet_no_aa", "--modes", "ideal,intensity",
            "--dataset", f"ideal={data}", "--dataset", f"intensity={data}", "model.dim=8"]
    assert REPRODUCE.main([*argv, "--dry-run"]) == 0
    printed = capsys.readouterr().out
    assert printed.count("[   new] usi3d/any/seed") == 3
    assert "[   new] liet_no_aa/ideal/seed0" in printed and "liet_no_aa/intensity" not in printed
    assert "[study] 4 runs" in printed and not out.exists()
    run_dir = out / "runs" / "liet_no_aa" / "ideal" / "seed0"
    run_dir.mkdir(parents=True)
    (run_dir / "DONE").write_text(json.dumps({"steps": 1000, "iters": 1000,
                                              "fingerprint": "0123456789ab"}))
    assert REPRODUCE.main([*argv, "--dry-run"]) == 0
    assert "[ stale] liet_no_aa/ideal/seed0" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="--stale retrain"):
        REPRODUCE.main(argv)
    assert (run_dir / "DONE").is_file(), "nothing moved or trained"
