"""Parameter counts of the reference networks (docs/reference.md) and of the three models, exactly."""

import pytest

import liet
from liet.models.discriminators import MultiScaleDiscriminator
from liet.models.encoders import ContentEncoder, StyleEncoder
from liet.models.generators import AdaINDecoder
from liet.models.mappings import StyleMapping, StyleMerger


def n(module) -> int:
    return sum(p.numel() for p in module.parameters())


@pytest.mark.parametrize(
    "style_dim,n_layer,style_enc,decoder,mlp,f_i,merger",
    [(32, 5, 2_771_104, 5_754_627, 1_126_912, 222_272, 222_240),
     (8, 3, 2_764_936, 5_754_627, 1_120_768, 72_208, 72_200)],
)
def test_part_counts(style_dim, n_layer, style_enc, decoder, mlp, f_i, merger):
    assert n(ContentEncoder(3)) == 5_385_856
    assert n(StyleEncoder(3, style_dim=style_dim)) == style_enc
    dec = AdaINDecoder(3, style_dim=style_dim)
    assert n(dec) - n(dec.mlp) == decoder
    assert n(dec.mlp) == mlp
    assert n(StyleMapping(style_dim, ("R", "S"), n_layer=n_layer)) == f_i
    assert n(StyleMerger(style_dim, n_layer=n_layer)) == merger
    dis = MultiScaleDiscriminator(3)
    assert n(dis) == 8_271_171
    assert n(dis.scales[0]) == 2_757_057


def test_usi3d_total_and_inference_path():
    m = liet.create_model("usi3d")
    assert n(m) == 62_102_351
    assert sum(n(x) for x in m.inference_modules().values()) == 22_142_310
    assert n(m.domains["I"]) == 15_038_499
    small = liet.create_model("usi3d", style_dim=8, n_layer=3)
    assert n(small) == 61_765_311
    assert sum(n(x) for x in small.inference_modules().values()) == 21_973_790


def test_liet_total_and_inference_path():
    m = liet.create_model("liet")
    assert n(m) == 93_674_710
    assert sum(n(x) for x in m.inference_modules().values()) == 22_150_534
    assert set(m.domains) == {"I", "L", "R", "S"}
    assert set(m.discriminators) == {"R", "S", "L", "I"}
    # a 1-channel domain changes only its first and last convolutions
    assert n(m.domains["I"]) - n(m.domains["L"]) == 2 * (2 * 49 * 64) + 2 * 49 * 64 + 2


def test_iid_li_total():
    m = liet.create_model("iid_li")
    assert n(m) - n(m.densifier) == 62_111_760
    assert n(m.densifier) > 0
    assert m.domain_channels["I"] == 4
