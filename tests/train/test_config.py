"""Typed configs: YAML, overrides, and errors that name the key."""

from __future__ import annotations

import re

import pytest
import yaml

from liet.train.config import ConfigError, TrainConfig, load_config, load_yaml, parse_overrides
from liet.train.methods import get_method, list_methods
from liet.train.recipe import main
from tests.train._helpers import CONFIGS


def recipe_config(name: str) -> type:
    return get_method(name).config_class


def test_defaults_are_the_papers_settings():
    cfg = load_config(recipe_config("liet"))
    assert (cfg.iters, cfg.data.crop, cfg.data.batch_size) == (1_000_000, 256, 1)
    assert (cfg.optim.lr, cfg.optim.beta1, cfg.optim.beta2) == (1e-4, 0.5, 0.999)
    assert (cfg.optim.weight_decay, cfg.optim.lr_step, cfg.optim.lr_gamma) == (1e-4, 100_000, 0.5)
    w = cfg.loss
    assert (w.adv, w.img, w.sty, w.cnt, w.kld, w.vgg, w.phy, w.aa) == (1, 100, 10, 1, 1, 1, 10, 100)
    assert w.smooth == 0 and w.ilc and w.instance_norm and w.grayscale
    u = load_config(recipe_config("usi3d")).loss
    assert (u.adv, u.img, u.sty, u.cnt, u.cyc, u.phy, u.kld, u.smooth) == (
        0.1, 10, 0.1, 0.1, 10, 1, 0.1, 1)
    i = load_config(recipe_config("iid_li")).loss
    assert i.smooth == 1 and i.ic == 1 and i.dense == 1


def test_overrides_are_typed_and_dotted():
    cfg = load_config(recipe_config("liet"), overrides=[
        "iters=10", "loss.aa=0", "model.dim=16", "model.pad_type=zero", "optim.lr=2e-4",
        "resume=auto", "data.root=null", "loss.ilc=false", "precision=bf16",
    ])
    assert cfg.iters == 10 and cfg.loss.aa == 0.0 and isinstance(cfg.loss.aa, float)
    assert (cfg.model.dim, cfg.model.pad_type, cfg.model.style_dim) == (16, "zero", 32)
    assert cfg.optim.lr == 2e-4 and cfg.resume == "auto" and cfg.data.root is None
    assert cfg.loss.ilc is False and cfg.precision == "bf16"


@pytest.mark.parametrize("override, key", [
    ("iters=abc", "iters"),
    ("data.crop=1.5", "data.crop"),
    ("loss.ilc=3", "loss.ilc"),
    ("precision=fp16", "precision"),
    ("seed=true", "seed"),
    ("model=3", "model"),
    ("out_dir=[1]", "out_dir"),
])
def test_wrong_type_names_the_key(override, key):
    with pytest.raises(ConfigError, match=rf"^{re.escape(key)}: expected"):
        load_config(recipe_config("liet"), overrides=[override])


@pytest.mark.parametrize("override, key, hint", [
    ("iter=3", "iter", "iters"),
    ("loss.aaa=0", "loss.aaa", "loss.aa"),
    ("data.crops=64", "data.crops", "data.crop"),
    ("bogus.x=1", "bogus", None),
])
def test_unknown_key_names_the_key(override, key, hint):
    with pytest.raises(ConfigError, match=rf"unknown config key '{re.escape(key)}'") as e:
        load_config(recipe_config("liet"), overrides=[override])
    if hint:
        assert f"did you mean '{hint}'" in str(e.value)


def test_usi3d_has_no_liet_switches():
    with pytest.raises(ConfigError, match="unknown config key 'loss.aa'"):
        load_config(recipe_config("usi3d"), overrides=["loss.aa=0"])


def test_duplicate_override_is_an_error():
    with pytest.raises(ConfigError, match="duplicate config key 'iters'"):
        parse_overrides(["iters=1", "iters=2"])
    with pytest.raises(ConfigError, match="conflicting overrides 'data' and 'data.crop'"):
        parse_overrides(["data={}", "data.crop=64"])
    with pytest.raises(ConfigError, match="key=value"):
        parse_overrides(["iters"])


@pytest.mark.parametrize("text, key, line", [
    ("iters: 1\nseed: 0\niters: 2\n", "iters", 3),
    ("data:\n  crop: 64\n  flip: true\n  crop: 128\n", "crop", 4),
])
def test_duplicate_yaml_key_is_an_error(tmp_path, text, key, line):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=rf"duplicate config key '{key}' in .*line {line}"):
        load_config(TrainConfig, path)


def test_yaml_errors(tmp_path):
    (tmp_path / "list.yaml").write_text("- 1\n")
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_yaml(tmp_path / "list.yaml")
    with pytest.raises(ConfigError, match="not found"):
        load_yaml(tmp_path / "missing.yaml")
    (tmp_path / "empty.yaml").write_text("")
    assert load_config(TrainConfig, tmp_path / "empty.yaml").iters == 1_000_000


def test_validation_names_the_key():
    with pytest.raises(ConfigError, match="data.crop"):
        load_config(recipe_config("liet"), overrides=["data.crop=62"])
    with pytest.raises(ConfigError, match="^device"):
        load_config(TrainConfig, overrides=["device=gpu"])


@pytest.mark.parametrize("name", ["liet", "usi3d", "iid_li"])
@pytest.mark.parametrize("override, message", [
    ("model.stlye_dim=8", r"unknown config key 'model.stlye_dim' \(did you mean 'model.style_dim'\?\)"),
    ("model.nosuch=3", r"unknown config key 'model.nosuch'; valid keys under 'model': dim, "),
    ("model.dim=abc", r"^model.dim: config key 'dim' must be an int, got 'abc'"),
    ("model.activ=swish", r"^model.activ: activ must be one of"),
    ("model.content_encoder=nope", r"^model.content_encoder: .*unknown encoder 'nope'; valid names: munit_content"),
    ("model.n_layer=1", r"^model.n_layer: n_layer must be >= 2"),
])
def test_the_model_section_is_typed_by_the_methods_model(name, override, message):
    with pytest.raises(ConfigError, match=message):
        load_config(recipe_config(name), overrides=[override])


def test_crop_follows_the_models_real_requirement():
    cfg = recipe_config("usi3d")
    assert load_config(cfg, overrides=["model.n_downsample=1", "data.crop=66"]).data.crop == 66
    with pytest.raises(ConfigError, match=r"^data.crop: .*multiples of 8 .* got 100"):
        load_config(cfg, overrides=["model.n_downsample=3", "data.crop=100"])
    assert load_config(cfg, overrides=["model.n_downsample=3", "data.crop=128"]).data.crop == 128
    with pytest.raises(ConfigError, match=r"^data.crop: .*at least 64 .* got 32"):
        load_config(cfg, overrides=["data.crop=32"])  # the 3-scale discriminator's smallest input
    assert load_config(cfg, overrides=["data.crop=32", "model.dis_num_scales=2"]).data.crop == 32
    # IID-LI's densification U-Net needs multiples of 4 even with one content downsampling
    with pytest.raises(ConfigError, match="multiples of 4"):
        load_config(recipe_config("iid_li"), overrides=["model.n_downsample=1", "data.crop=66"])


def test_the_config_as_run_reloads(tmp_path):
    from liet.train.config import dump_config

    cfg = load_config(recipe_config("iid_li"), overrides=["model.dim=16", "loss.ic=0"])
    dump_config(cfg, tmp_path / "config.yaml", "header")
    again = load_config(recipe_config("iid_li"), tmp_path / "config.yaml")
    assert again == cfg and again.model.dim == 16 and "densifier_width" in yaml.safe_load(
        (tmp_path / "config.yaml").read_text())["model"]


def test_yaml_floats_without_a_dot(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("optim:\n  lr: 1e-4\n")  # YAML 1.1 reads this as a string
    assert load_config(TrainConfig, path).optim.lr == 1e-4


def _keys(tree: dict, prefix: str = "") -> set[str]:
    out = set()
    for k, v in tree.items():
        key = f"{prefix}{k}"
        out.add(key)
        if isinstance(v, dict):
            out |= _keys(v, key + ".")
    return out


PRESETS = [(name, role, get_method(name).preset_path(role))
           for name in list_methods() for role in get_method(name).presets]


def test_every_shipped_config_is_a_registered_preset():
    assert sorted(p for _, _, p in PRESETS) == sorted(CONFIGS.glob("*.yaml"))


@pytest.mark.parametrize("name, role, path", PRESETS, ids=lambda v: getattr(v, "name", str(v)))
def test_shipped_configs(name, role, path):
    cfg_cls = recipe_config(name)
    load_config(cfg_cls, path)  # loads and validates
    lines = path.read_text().splitlines()
    assert lines[0].startswith(f"# Launch: python recipes/{name}.py --config "
                               f"recipes/configs/{path.name}")
    for line in lines:  # every key has a one-line comment
        if line.strip() and not line.lstrip().startswith("#"):
            assert re.search(r"\S\s+# \S", line), f"{path.name}: no comment on {line!r}"
    # every key of the typed config is spelled out
    import dataclasses

    expected = _keys(dataclasses.asdict(cfg_cls()))
    got = _keys(yaml.safe_load(path.read_text()))
    assert expected - got == set(), f"{path.name} lacks keys {sorted(expected - got)}"


def test_recipe_cli_error_exits_naming_the_key(capsys):
    assert main("liet", ["iters=abc"]) == 2
    err = capsys.readouterr().err
    assert err == "recipes/liet.py: error: iters: expected int, got str 'abc'\n"


@pytest.mark.parametrize("name", ["liet", "usi3d", "iid_li"])
def test_help_shows_examples_valid_for_the_method(name, capsys):
    with pytest.raises(SystemExit) as e:
        main(name, ["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    examples = get_method(name).examples
    assert examples and " ".join(examples) in " ".join(out.split())
    load_config(recipe_config(name), overrides=list(examples))  # every example is valid
    for switch in ("loss.aa", "loss.ilc", "loss.ic="):  # other methods' switches are not shown
        if not any(ex.startswith(switch) for ex in examples):
            assert switch not in out, (name, switch)


@pytest.mark.parametrize("name, override, key", [
    ("liet", "loss.aa=-1", "loss.aa"),
    ("liet", "loss.img=.inf", "loss.img"),
    ("usi3d", "loss.smooth=.nan", "loss.smooth"),
    ("iid_li", "loss.holdout=1.5", "loss.holdout"),
])
def test_loss_values_are_checked(name, override, key):
    with pytest.raises(ConfigError, match=rf"^{re.escape(key)}:"):
        load_config(recipe_config(name), overrides=[override])
