"""LIET's LiDAR-path switches: the anchor term, L_AA's schedule, and where gradients go."""

from __future__ import annotations

from dataclasses import fields

import pytest

import liet
from liet.train import get_method
from liet.train.objectives import LIETLossConfig, LIETObjective
from tests.train._helpers import CONFIGS, TINY_MODEL, random_batch, train_tiny, train_tiny_liet

ALL_OFF = {"adv": 0.0, "img": 0.0, "sty": 0.0, "cnt": 0.0, "kld": 0.0, "vgg": 0.0,
           "phy": 0.0, "aa": 0.0, "smooth": 0.0, "anchor": 0.0}


def grads_by_part(model) -> dict[str, bool]:
    """Part -> whether any of its parameters got a non-zero gradient."""
    parts = {
        "E_I": [model.domains["I"].content_encoder, model.domains["I"].style_encoder],
        "E_L": [model.domains["L"].content_encoder, model.domains["L"].style_encoder],
        "f_I": [model.mappings["I"]], "f_L": [model.mappings["L"]],
        "G_R": [model.domains["R"].generator], "G_S": [model.domains["S"].generator],
    }
    return {name: any(p.grad is not None and p.grad.abs().sum() > 0
                      for m in mods for p in m.parameters())
            for name, mods in parts.items()}


def one_term(term: str, **switches):
    model = liet.create_model("liet", **TINY_MODEL)
    obj = LIETObjective(LIETLossConfig(**{**ALL_OFF, term: 1.0}, vgg_pretrained=False, **switches))
    total, logs = obj.generator_loss(model, random_batch())
    assert set(logs) == {term}
    total.backward()
    return grads_by_part(model)


def test_anchor_trains_the_lidar_path_only():
    g = one_term("anchor")
    assert g["E_L"] and g["f_L"] and g["G_R"]
    assert not (g["E_I"] or g["f_I"] or g["G_S"])


def test_aa_still_trains_the_image_path_only():
    g = one_term("aa", aa_masked_statistics=True)
    assert g["E_I"] and g["f_I"] and g["G_R"]
    assert not (g["E_L"] or g["f_L"] or g["G_S"])


def test_anchor_is_zero_for_a_path_that_reproduces_the_intensity():
    obj = LIETObjective(LIETLossConfig(**{**ALL_OFF, "anchor": 1.0}, vgg_pretrained=False))
    b = random_batch()
    gray = b["lidar"].expand(-1, 3, -1, -1)
    assert obj.anchor_loss(0.5 * gray + 0.2, b["lidar"], b["mask"]) < 1e-3
    assert obj.anchor_loss(1 - gray, b["lidar"], b["mask"]) > 1.0  # inverted: large


def test_aa_schedule_factor():
    cfg = LIETLossConfig(aa_start=10, aa_ramp=4)
    assert [cfg.aa_factor(s) for s in (0, 9, 10, 11, 13, 100)] == [0, 0, 0.25, 0.5, 1, 1]
    assert LIETLossConfig(aa_start=3).aa_factor(2) == 0 and LIETLossConfig(aa_start=3).aa_factor(3) == 1
    assert LIETLossConfig().aa_factor(0) == 1.0  # the paper: from the first step
    with pytest.raises(ValueError, match="aa_start"):
        LIETLossConfig(aa_start=-1).validate()


def test_scheduled_aa_is_skipped_then_ramped_into_the_total():
    model = liet.create_model("liet", **TINY_MODEL)
    obj = LIETObjective(LIETLossConfig(vgg_pretrained=False, vgg=0.0, aa_start=5, aa_ramp=2))
    b = random_batch()
    obj.step = 4
    total, logs = obj.generator_loss(model, b)
    assert "aa" not in logs and "aa" not in obj.generator_term_names
    assert total.item() == pytest.approx(sum(obj.weights[k] * v for k, v in logs.items()), rel=1e-5)
    obj.step = 5  # first step of the ramp: half the weight
    total, logs = obj.generator_loss(model, b)
    assert "aa" in logs
    expected = sum(obj.weights[k] * v * (0.5 if k == "aa" else 1.0) for k, v in logs.items())
    assert total.item() == pytest.approx(expected, rel=1e-5)


def test_paper_preset_is_eq9_exactly():
    cfg = get_method("liet").load_config(CONFIGS / "liet.yaml")
    paper = LIETLossConfig()
    for f in fields(LIETLossConfig):
        if f.name != "vgg_weights":
            assert getattr(cfg.loss, f.name) == getattr(paper, f.name), f.name
    assert cfg.loss.weights() == {"adv": 1.0, "img": 100.0, "sty": 10.0, "cnt": 1.0,
                                  "kld": 1.0, "vgg": 1.0, "phy": 10.0, "aa": 100.0,
                                  "smooth": 0.0, "anchor": 0.0}
    assert (cfg.loss.aa_start, cfg.loss.aa_ramp, cfg.loss.aa_masked_statistics) == (0, 0, False)


def test_training_logs_lidar_path_diagnostics(tiny_data, tmp_path):
    records = train_tiny("liet", [
        "iters=2", "device=cpu", "threads=1", "progress=false", "log_every=1", "image_every=0",
        "eval_every=2", "save_every=0", f"run_dir={tmp_path / 'run'}", f"data.root={tiny_data}",
        "data.crop=64", "loss.vgg=0", "loss.anchor=100", "loss.aa_start=1",
        *[f"model.{k}={v}" for k, v in TINY_MODEL.items()]], tmp_path / "run")
    terms = [r for r in records if "g/total" in r]
    assert "g/aa" not in terms[0] and "g/aa" in terms[1]  # aa_start=1
    assert all("g/anchor" in r for r in terms)
    evals = [r for r in records if "eval/lidar_path/rank_corr" in r]
    assert len(evals) == 1 and evals[0]["step"] == 2
    assert "eval/lidar_fill/all/whdr" in evals[0] and "eval/lidar_path/aa" in evals[0]


@pytest.mark.parametrize("mode", ["ratio", "flat"])
def test_local_aa_modes_train_the_image_path_only(mode):
    g = one_term("aa", aa_mode=mode)
    assert g["E_I"] and g["f_I"] and g["G_R"]
    assert not (g["E_L"] or g["f_L"])


def test_step_diagnostics_and_the_early_inversion_warning(tiny_data, tmp_path, monkeypatch):
    """An inverted LiDAR path shows in diag/rank_corr and one warning line within 10 logs."""
    original = LIETObjective.generator_terms

    def inverted_last(self, model, batch):
        terms = original(self, model, batch)
        x_rl, lidar, mask = self._last_lidar_path
        self._last_lidar_path = ((1 - lidar).expand_as(x_rl), lidar, mask)  # a perfect inversion
        return terms

    monkeypatch.setattr(LIETObjective, "generator_terms", inverted_last)
    records, lines, _ = train_tiny_liet(tiny_data, tmp_path / "run", monkeypatch)
    corrs = [r["diag/rank_corr"] for r in records if "diag/rank_corr" in r]
    assert len(corrs) == 10 and all(c == pytest.approx(-1.0) for c in corrs)
    warnings = [x for x in lines if "WARNING inverted LiDAR path" in x]
    assert len(warnings) == 1 and "step 10" in warnings[0] and "diag/rank_corr -1.00" in warnings[0]


def test_data_lidar_selects_the_embedded_sensor_mode(monkeypatch, tmp_path):
    from liet.data.synthetic.sensor import LIDAR_MODES
    from liet.train import data as train_data
    from liet.train.config import ConfigError, DataConfig

    seen = []
    monkeypatch.setattr(train_data, "ensure_synthetic_dataset",
                        lambda **kw: seen.append(kw["lidar"]) or tmp_path)
    for mode in LIDAR_MODES:
        root, domains = train_data.resolve_data_roots(DataConfig(lidar=mode))
        assert root == domains == tmp_path
    assert seen == list(LIDAR_MODES)
    assert train_data.resolve_data_roots(DataConfig(root=str(tmp_path), lidar="ideal"))[0] == tmp_path
    assert seen == list(LIDAR_MODES)  # a given root is used as it is
    with pytest.raises(ConfigError, match="data.lidar"):
        get_method("usi3d").load_config(overrides=["data.lidar=perfect"])


def test_lidar_gamma_compares_in_linear_light():
    """With lidar_gamma the anchor sees albedo ** gamma: an albedo that is the intensity's
    gamma encoding (L ** (1 / 2.2)) is then a perfect match, not a bent one."""
    b = random_batch()
    lidar, mask = b["lidar"], b["mask"]
    encoded = (lidar ** (1 / 2.2)).expand(-1, 3, -1, -1)
    as_stored = LIETObjective(LIETLossConfig(**{**ALL_OFF, "anchor": 1.0}, vgg_pretrained=False))
    linear = LIETObjective(LIETLossConfig(**{**ALL_OFF, "anchor": 1.0}, vgg_pretrained=False,
                                          lidar_gamma=2.2))
    bent = as_stored.anchor_loss(as_stored._linear(encoded), lidar, mask)
    exact = linear.anchor_loss(linear._linear(encoded), lidar, mask)
    assert exact < 1e-3 < bent
    with pytest.raises(ValueError, match="lidar_gamma"):
        LIETLossConfig(lidar_gamma=0).validate()
