"""The three objectives on tiny models: terms, graphs, switches, encodings computed once."""

from __future__ import annotations

import math

import pytest
import torch

import liet
from liet.train.methods import get_method
from liet.train.objectives import (
    IIDLILossConfig,
    IIDLIObjective,
    LIETLossConfig,
    LIETObjective,
    USI3DLossConfig,
    USI3DObjective,
    VGGWeightsError,
    check_vgg_weights,
)
from tests.train._helpers import TINY_MODEL, random_batch


def make(name: str, **loss):
    """The method's model and objective (a random VGG for LIET: no weights can be loaded)."""
    method = get_method(name)
    model = liet.create_model(method.model, **TINY_MODEL)
    return model, method.make_objective(method.loss(**{**method.benchmark_loss, **loss}))


def test_the_methods_pair_their_objectives_and_loss_configs():
    pairs = {"usi3d": (USI3DObjective, USI3DLossConfig), "iid_li": (IIDLIObjective, IIDLILossConfig),
             "liet": (LIETObjective, LIETLossConfig)}
    for name, (objective, loss) in pairs.items():
        method = get_method(name)
        assert (method.model, method.objective, method.loss) == (name, objective, loss)
        assert isinstance(make(name)[1], objective)


EXPECTED = {
    "usi3d": ("adv", "img", "sty", "cnt", "cyc", "phy", "kld", "smooth"),
    "iid_li": ("adv", "img", "sty", "cnt", "cyc", "phy", "kld", "smooth", "ic", "dense"),
    "liet": ("adv", "img", "sty", "cnt", "kld", "vgg", "phy", "aa"),
}


@pytest.mark.parametrize("name", ["usi3d", "iid_li", "liet"])
def test_terms_are_finite_and_named(name):
    model, obj = make(name)
    b = random_batch()
    d_total, d_terms = obj.discriminator_loss(model, b)
    g_total, g_terms = obj.generator_loss(model, b)
    assert set(obj.generator_term_names) == set(EXPECTED[name]) == set(g_terms)
    assert set(d_terms) == {"adv"}
    for v in [*g_terms.values(), *d_terms.values(), g_total.item(), d_total.item()]:
        assert isinstance(v, float) and math.isfinite(v)
    w = obj.weights
    assert g_total.item() == pytest.approx(sum(w[k] * v for k, v in g_terms.items()), rel=1e-5)


ADVERSARIAL_PARTS = {
    "usi3d": ({"RI", "RS", "SI", "SR"}, {"RI", "RIz", "RS", "SI", "SIz", "SR"}),
    "iid_li": ({"RI", "RS", "SI", "SR"}, {"RI", "RIz", "RS", "SI", "SIz", "SR"}),
    "liet": ({"RI", "RL", "SI", "SL", "LI", "IL"}, {"RI", "RL", "SI", "SL", "LI", "IL"}),
}


@pytest.mark.parametrize("name", ["usi3d", "iid_li", "liet"])
def test_step_diagnostics_split_the_adversarial_terms_by_translation(name):
    """diag/d_adv/<translation> and diag/g_adv/<translation>: one per fake the
    discriminators score, each a non-negative loss, summing to d/adv and g/adv."""
    model, obj = make(name)
    b = random_batch()
    assert not any("_adv/" in k for k in obj.step_diagnostics())  # nothing before a step
    _, d_terms = obj.discriminator_loss(model, b)
    _, g_terms = obj.generator_loss(model, b)
    diag = obj.step_diagnostics()
    d_parts = {k.split("/")[1]: v for k, v in diag.items() if k.startswith("d_adv/")}
    g_parts = {k.split("/")[1]: v for k, v in diag.items() if k.startswith("g_adv/")}
    assert (set(d_parts), set(g_parts)) == ADVERSARIAL_PARTS[name]
    assert all(v >= 0 and math.isfinite(v) for v in [*d_parts.values(), *g_parts.values()])
    assert sum(d_parts.values()) == pytest.approx(d_terms["adv"], rel=1e-5)
    assert sum(g_parts.values()) == pytest.approx(g_terms["adv"], rel=1e-5)
    # each part is its own translation's loss, not a share of the total
    assert len(set(round(v, 6) for v in g_parts.values())) > 1


@pytest.mark.parametrize("name", ["usi3d", "iid_li", "liet"])
def test_discriminator_step_builds_no_generator_graph(name):
    model, obj = make(name)
    d_total, _ = obj.discriminator_loss(model, random_batch(1))
    d_total.backward()
    assert all(p.grad is None for p in model.generator_parameters())
    assert any(p.grad is not None for p in model.discriminator_parameters())


def test_liet_without_ilc_leaves_d_l_and_d_i_unused():
    model, obj = make("liet", ilc=False, aa=0.0, smooth=1.0)
    assert set(obj.generator_term_names) == {"adv", "img", "sty", "cnt", "kld", "vgg", "phy",
                                             "smooth"}
    d_total, _ = obj.discriminator_loss(model, random_batch(1))
    d_total.backward()
    for d in ("L", "I"):
        assert all(p.grad is None for p in model.discriminators[d].parameters())
    for d in ("R", "S"):
        assert all(p.grad is not None for p in model.discriminators[d].parameters())
    model.zero_grad(set_to_none=True)
    g_total, terms = obj.generator_loss(model, random_batch(1))
    assert "aa" not in terms
    g_total.backward()
    # without the ILC paths nothing decodes x_LI or x_IL: the L-style mapping's I code is unused
    assert all(p.grad is None for d in ("L", "I") for p in model.discriminators[d].parameters())


def _count_encodings(model, monkeypatch):
    calls: list[tuple[str, int]] = []
    original = type(model).encode

    def encode(self, domain, x):
        calls.append((domain, id(x)))
        return original(self, domain, x)

    monkeypatch.setattr(type(model), "encode", encode)
    for attr in ("encode_content", "encode_style"):
        orig = getattr(type(model), attr)

        def part(self, domain, x, _orig=orig):
            calls.append((domain, id(x)))
            return _orig(self, domain, x)

        monkeypatch.setattr(type(model), attr, part)
    return calls


@pytest.mark.parametrize("name, n_encodings", [("usi3d", 9), ("iid_li", 9), ("liet", 10)])
def test_each_encoding_is_computed_once(name, n_encodings, monkeypatch):
    model, obj = make(name)
    b = random_batch(1)
    calls = _count_encodings(model, monkeypatch)
    obj.generator_loss(model, b)
    assert len(calls) == n_encodings  # inputs + one re-encoding per translation
    assert len(set(calls)) == len(calls)  # no input is encoded twice


def test_kld_compares_with_the_domain_samples_styles(monkeypatch):
    from liet.losses import KLDLoss

    model, obj = make("liet")
    b = random_batch(1)
    seen = []
    monkeypatch.setattr(KLDLoss, "forward", lambda self, pairs, ref=None: seen.append(pairs)
                        or torch.zeros(()))
    obj.generator_loss(model, b)
    (p_ri, p_r), (p_si, p_s) = seen[0]
    with torch.no_grad():
        assert torch.allclose(p_r, model.encode_style("R", model.to_network(b["domain_albedo"])))
        assert torch.allclose(p_s, model.encode_style("S", model.to_network(b["domain_shade"])))
        codes = model.map_style("I", model.encode_style("I", model.prepare_image(b["image"])))
        assert torch.allclose(p_ri, codes["R"]) and torch.allclose(p_si, codes["S"])


def test_iid_li_image_input_is_prepare_image():
    model, obj = make("iid_li")
    b = random_batch(1)
    with torch.no_grad():
        x_i, x_i01, extra = obj.image_input(model, b)
        assert torch.allclose(x_i, model.prepare_image(b["image"], b["lidar"], b["mask"]))
        assert x_i.shape[1] == 4 and torch.allclose(model.to_network(x_i01), x_i)
    assert set(extra) == {"dense"}


def test_liet_generated_lidar_is_masked():
    model, obj = make("liet")
    y = torch.rand(1, 1, 8, 8) * 2 - 1
    mask = (torch.rand(1, 1, 8, 8) > 0.5).float()
    out = obj._mask_lidar(model, y, mask)
    assert torch.all(out[mask == 0] == model.to_network(torch.zeros(())))
    assert torch.allclose(out[mask == 1], y[mask == 1], atol=1e-6)
    _, obj_raw = make("liet", mask_lidar=False)
    assert obj_raw._mask_lidar(model, y, mask) is y


def test_vgg_weights_are_required_for_the_pretrained_loss(tmp_path, monkeypatch):
    monkeypatch.delenv("LIET_VGG19_WEIGHTS", raising=False)
    with pytest.raises(VGGWeightsError, match="loss.vgg_weights is not set.*loss.vgg=0"):
        check_vgg_weights(LIETLossConfig())
    with pytest.raises(VGGWeightsError, match="no such file"):
        check_vgg_weights(LIETLossConfig(vgg_weights=str(tmp_path / "vgg19.pth")))
    assert check_vgg_weights(LIETLossConfig(vgg=0.0)) is None
    assert check_vgg_weights(LIETLossConfig(vgg_pretrained=False)) is None
    (tmp_path / "vgg19.pth").write_bytes(b"")
    assert check_vgg_weights(LIETLossConfig(vgg_weights=str(tmp_path / "vgg19.pth"))).is_file()


@pytest.mark.parametrize("name", ["usi3d", "iid_li", "liet"])
def test_visuals(name):
    model, obj = make(name)
    panels, masks = obj.visuals(model, random_batch(1))
    assert {"input", "albedo", "shade", "lidar"} <= set(panels)
    for k, v in panels.items():
        assert v.shape[0] == 1 and v.shape[-2:] == (64, 64) and 0 <= v.min() <= v.max() <= 1, k
    assert set(masks) <= set(panels)


@pytest.mark.parametrize("detach", [False, True])
def test_iid_li_dense_detach_leaves_the_densifier_to_its_own_term(detach):
    """Jointly trained, every I-domain term reaches the densification module through the
    densified map; with ``dense_detach`` only the ``dense`` term does."""
    model, obj = make("iid_li", dense_detach=detach)
    terms = obj.generator_terms(model, random_batch(1))
    others = sum(v for k, v in terms.items() if k != "dense")
    params = list(model.densifier.parameters())
    grads = torch.autograd.grad(others, params, allow_unused=True, retain_graph=True)
    reached = any(g is not None and g.abs().sum() > 0 for g in grads)
    assert reached is not detach
    own = torch.autograd.grad(terms["dense"], params, allow_unused=True)
    assert all(g is not None for g in own) and any(g.abs().sum() > 0 for g in own)
    with torch.no_grad():  # the switch changes no value: only where gradients flow
        torch.manual_seed(0)
        x_i, x_i01, _ = obj.image_input(model, random_batch(1))
        assert torch.allclose(x_i, model.prepare_image(*(random_batch(1)[k] for k in ("image", "lidar", "mask"))))


def test_iid_li_lidar_gamma_decodes_the_albedo_for_intensity_consistency():
    """``loss.lidar_gamma`` reaches the ic term: it scores gray(x_RI ** gamma) against the
    LiDAR, the other terms are unchanged; gamma <= 0 is refused by name."""
    from liet.losses.functional import intensity_consistency_loss

    batch = random_batch(1)
    values, albedos = {}, {}
    for gamma in (1.0, 2.2):
        torch.manual_seed(0)
        model, obj = make("iid_li", lidar_gamma=gamma)
        assert obj.ic_loss.albedo_gamma == gamma
        forward = obj.ic_loss.forward
        obj.ic_loss.forward = lambda a, *rest, f=forward, g=gamma: (albedos.__setitem__(g, a), f(a, *rest))[1]
        torch.manual_seed(1)
        values[gamma] = obj.generator_terms(model, batch)
    torch.testing.assert_close(albedos[1.0], albedos[2.2])  # the same x_RI, scored differently
    lidar, mask = batch["lidar"], batch["mask"]
    assert values[2.2]["ic"].item() == pytest.approx(
        intensity_consistency_loss(albedos[2.2] ** 2.2, lidar, mask).item(), rel=1e-4)
    assert values[1.0]["ic"].item() == pytest.approx(
        intensity_consistency_loss(albedos[1.0], lidar, mask).item(), rel=1e-4)
    assert abs(values[1.0]["ic"].item() - values[2.2]["ic"].item()) > 1e-3
    for k in ("img", "phy", "cyc", "dense"):
        assert values[1.0][k].item() == pytest.approx(values[2.2][k].item(), rel=1e-5), k
    with pytest.raises(ValueError, match="loss.lidar_gamma must be > 0"):
        IIDLILossConfig(lidar_gamma=0.0).validate()
