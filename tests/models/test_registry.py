import pytest

import liet
from liet.models import ENCODERS, GENERATORS, MODELS, Registry, list_parts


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


def test_unknown_name_lists_valid_ones():
    with pytest.raises(KeyError, match="valid names: .*liet.*usi3d"):
        MODELS.build("no_such_model")
    with pytest.raises(KeyError, match="unknown encoder 'x'"):
        ENCODERS.get("x")


def test_public_entry_points():
    names = liet.list_models()
    for n in ("usi3d", "iid_li", "liet"):
        assert n in names
    assert liet.list_models("us*") == ["usi3d"]
    parts = list_parts()
    assert "munit_content" in parts["encoder"] and "munit_style" in parts["encoder"]
    assert "adain_decoder" in GENERATORS.list()


def test_unknown_override_names_the_key():
    with pytest.raises(TypeError, match="unknown config key 'dimm'"):
        liet.create_model("liet", dimm=3)
    with pytest.raises(TypeError, match="'dim' must be an int"):
        liet.create_model("liet", dim="16")
    with pytest.raises(ValueError, match="activ"):
        liet.create_model("usi3d", activ="swish")


def test_swapping_a_part_is_a_config_change():
    @ENCODERS.register(name="_test_content_zero_pad")
    def _zero_pad(in_ch, dim=64, n_downsample=2, n_res=4, activ="relu", **_):
        from liet.models.encoders import ContentEncoder

        return ContentEncoder(in_ch, dim, n_downsample, n_res, activ, pad_type="zero")

    try:
        m = liet.create_model("usi3d", dim=8, style_dim=4, mlp_dim=16, n_layer=3,
                              content_encoder="_test_content_zero_pad")
        from torch import nn

        pad = m.domains["I"].content_encoder.blocks[0].pad
        assert isinstance(pad, nn.ZeroPad2d)
    finally:
        ENCODERS._builders.pop("_test_content_zero_pad")
