from dataclasses import dataclass

import pytest
import torch
from torch import nn

import liet
from liet.models import (
    DENSIFIERS,
    ENCODERS,
    GENERATORS,
    MODELS,
    ModelConfig,
    Registry,
    list_parts,
    model_config,
)
from liet.models.encoders import ContentEncoder

SMALL = dict(dim=8, style_dim=4, mlp_dim=16, n_layer=3, n_res=1, dis_dim=8)


def test_register_build_list():
    reg = Registry("widget")

    @reg.register
    def small(width=1):
        return ("small", width)

    @reg.register(name="big_one")
    def _big():
        return "big"

    assert reg.build("small", width=3) == ("small", 3)
    assert reg.build("big_one") == "big"
    assert reg.list() == ["big_one", "small"]
    assert reg.list("s*") == ["small"]
    assert "small" in reg and "nope" not in reg


def test_duplicate_name_is_an_error():
    reg = Registry("widget")
    reg.register(lambda: 1, name="a")
    with pytest.raises(ValueError, match="already registered"):
        reg.register(lambda: 2, name="a")
    with pytest.raises(TypeError, match="options must be a dataclass"):
        reg.register(lambda: 3, name="b", options={"width": 1})


def test_unknown_name_lists_valid_ones():
    with pytest.raises(KeyError, match="valid names: .*liet.*usi3d"):
        MODELS.build("no_such_model")
    with pytest.raises(KeyError, match="unknown encoder 'x'"):
        ENCODERS.get("x")
    with pytest.raises(KeyError, match="densifier: unknown densifier 'x'; valid names: nearest, unet"):
        liet.create_model("iid_li", densifier="x")


def test_public_entry_points():
    names = liet.list_models()
    for n in ("usi3d", "iid_li", "liet"):
        assert n in names
    assert liet.list_models("us*") == ["usi3d"]
    parts = list_parts()
    assert "munit_content" in parts["encoder"] and "munit_style" in parts["encoder"]
    assert "adain_decoder" in GENERATORS.list()
    assert parts["densifier"] == ["nearest", "unet"] and "unet" in DENSIFIERS


def test_unknown_override_names_the_key():
    with pytest.raises(TypeError, match="unknown config key 'dimm'"):
        liet.create_model("liet", dimm=3)
    with pytest.raises(TypeError, match=r"'stlye_dim' \(did you mean 'style_dim'\?\)") as e:
        liet.create_model("liet", stlye_dim=8)
    assert e.value.key == "stlye_dim" and "style_dim" in e.value.valid
    with pytest.raises(TypeError, match="'dim' must be an int"):
        liet.create_model("liet", dim="16")
    with pytest.raises(ValueError, match="activ"):
        liet.create_model("usi3d", activ="swish")
    with pytest.raises(ValueError, match="n_layer must be >= 2") as e:
        model_config("usi3d", {"n_layer": 1})
    assert e.value.key == "n_layer"


def test_each_part_gets_only_its_own_options(monkeypatch):
    seen = {}
    real = ENCODERS.get("munit_style")

    def spy(in_ch, opts):
        seen[in_ch] = opts
        return real(in_ch, opts)

    monkeypatch.setitem(ENCODERS._builders, "munit_style", spy)
    liet.create_model("liet", style_n_downsample=3, **SMALL)
    assert set(seen) == {3, 1}  # one style encoder per domain channel count
    opts = seen[1]
    assert type(opts).__name__ == "MunitStyleOptions"
    assert (opts.dim, opts.style_dim, opts.style_n_downsample) == (8, 4, 3)
    assert not hasattr(opts, "dis_dim") and not hasattr(opts, "mlp_dim")


def test_the_default_config_is_the_reference_keys():
    keys = set(ModelConfig.from_overrides("usi3d", {}).to_dict())
    assert keys == {"dim", "style_dim", "mlp_dim", "n_layer", "n_res", "n_downsample",
                    "style_n_downsample", "activ", "pad_type", "content_encoder",
                    "style_encoder", "generator", "discriminator", "mapping", "merger",
                    "densifier", "dis_dim", "dis_n_layer", "dis_num_scales", "dis_norm",
                    "dis_activ", "dis_pad_type", "densifier_width", "input_range"}


def test_size_multiple_covers_every_part():
    """IID-LI's U-Net halves twice: with one content downsampling the model still pads to 4."""
    m = liet.create_model("iid_li", n_downsample=1, **SMALL, densifier_width=4)
    assert m.size_multiple == 4
    albedo, _ = m.decompose(torch.rand(1, 3, 30, 42), torch.rand(1, 1, 30, 42))
    assert albedo.shape == (1, 3, 30, 42)
    assert liet.create_model("usi3d", n_downsample=3, **SMALL).size_multiple == 8
    cfg = model_config("liet", {"n_downsample": 1, "dis_n_layer": 3, "dis_num_scales": 2})
    assert liet.models.input_requirements("liet", cfg) == (2, 16)
    assert liet.models.input_requirements("retinex", {}) == (1, 1)


# ---------------------------------------------------------------- a custom part
@dataclass
class GainContentOptions:
    """A content encoder with a key of its own (``gain``) besides the shared sizes."""

    dim: int = 64
    n_downsample: int = 2
    n_res: int = 4
    activ: str = "relu"
    gain: float = 1.0

    def validate(self) -> None:
        if self.gain <= 0:
            raise ValueError("gain must be > 0")


class GainContent(ContentEncoder):
    def __init__(self, in_ch, opts):
        super().__init__(in_ch, opts.dim, opts.n_downsample, opts.n_res, opts.activ, "zero")
        self.register_buffer("gain", torch.tensor(opts.gain))

    def forward(self, x):
        return super().forward(x) * self.gain


@pytest.fixture
def gain_encoder():
    ENCODERS.register(GainContent, name="_test_gain_content", options=GainContentOptions)
    yield "_test_gain_content"
    ENCODERS._builders.pop("_test_gain_content")
    ENCODERS._options.pop("_test_gain_content")


def test_a_custom_part_adds_its_option_and_round_trips(gain_encoder, tmp_path):
    m = liet.create_model("usi3d", content_encoder=gain_encoder, gain=0.5, **SMALL)
    enc = m.domains["I"].content_encoder
    assert isinstance(enc, GainContent) and enc.gain.item() == 0.5
    assert isinstance(enc.blocks[0].pad, nn.ZeroPad2d)
    assert m.config["gain"] == 0.5 and m.config["content_encoder"] == gain_encoder
    path = tmp_path / "gain.safetensors"
    liet.save_model(m, path)
    loaded = liet.load_model(path)
    assert loaded.config == m.config
    assert loaded.domains["I"].content_encoder.gain.item() == 0.5
    image = torch.rand(1, 3, 32, 32)
    torch.testing.assert_close(loaded.decompose(image)[0], m.decompose(image)[0])
    # the key exists only with the part that declares it; its own checks run
    with pytest.raises(TypeError, match="unknown config key 'gain'"):
        liet.create_model("usi3d", gain=0.5)
    with pytest.raises(ValueError, match="gain must be > 0"):
        liet.create_model("usi3d", content_encoder=gain_encoder, gain=0.0)
    with pytest.raises(TypeError, match="'gain' must be a float"):
        liet.create_model("usi3d", content_encoder=gain_encoder, gain="high")


def test_a_part_without_options_or_with_a_clashing_key_is_refused():
    ENCODERS.register(lambda in_ch, opts: None, name="_test_no_options")

    @dataclass
    class Clash:
        dim: str = "wide"

    ENCODERS.register(lambda in_ch, opts: None, name="_test_clash", options=Clash)
    try:
        with pytest.raises(TypeError, match="registered without options"):
            liet.create_model("usi3d", content_encoder="_test_no_options")
        with pytest.raises(TypeError, match="declares 'dim' as str"):
            liet.create_model("usi3d", style_encoder="_test_clash")
    finally:
        for name in ("_test_no_options", "_test_clash"):
            ENCODERS._builders.pop(name)
            ENCODERS._options.pop(name, None)


def test_the_examples_of_docs_parts_md_run(tmp_path, monkeypatch):
    import re
    from pathlib import Path

    monkeypatch.chdir(tmp_path)
    text = (Path(__file__).parents[2] / "docs" / "parts.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 2
    try:
        namespace: dict = {}
        for block in blocks:
            exec(block, namespace)
        model = liet.load_model(tmp_path / "m.safetensors")
        assert model.config["content_norm"] == "none"
        assert liet.create_model("rs_only", **SMALL).merger is None
    finally:
        ENCODERS._builders.pop("zero_pad_content", None)
        ENCODERS._options.pop("zero_pad_content", None)
        MODELS._builders.pop("rs_only", None)
        MODELS._options.pop("rs_only", None)
