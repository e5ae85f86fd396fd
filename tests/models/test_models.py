"""Model behaviour: shapes, value ranges, padding, dtypes, input checks, API surface."""

import pytest
import torch

import liet

SMALL = dict(dim=8, style_dim=4, mlp_dim=16, n_layer=3)


@pytest.fixture(params=["usi3d", "iid_li", "liet"])
def name(request):
    return request.param


def _inputs(b=1, h=64, w=64, dtype=torch.float32):
    g = torch.Generator().manual_seed(1)
    image = torch.rand(b, 3, h, w, generator=g, dtype=dtype)
    lidar = torch.rand(b, 1, h, w, generator=g, dtype=dtype) * (torch.rand(b, 1, h, w, generator=g) > 0.8)
    return image, lidar


def test_decompose_shapes_and_range(name):
    model = liet.create_model(name, **SMALL)
    image, lidar = _inputs(2, 30, 41)
    albedo, shade = model.decompose(image, lidar if model.needs_lidar else None)
    assert albedo.shape == shade.shape == (2, 3, 30, 41)
    for t in (albedo, shade):
        assert t.dtype == torch.float32 and torch.isfinite(t).all()
        assert t.min() >= 0 and t.max() <= 1
    assert model.training  # mode restored
    assert not albedo.requires_grad


def test_padding_crops_back_to_the_same_values(name):
    """A 64x64 input gives the same result as its padded path would (no off-by-one crop)."""
    model = liet.create_model(name, **SMALL)
    image, lidar = _inputs(1, 64, 64)
    kw = {"lidar": lidar} if model.needs_lidar else {}
    a1, _ = model.decompose(image, **kw)
    with torch.no_grad():
        model.eval()
        a2, _ = model(image, lidar if model.needs_lidar else None)
    torch.testing.assert_close(a1, a2)


def test_float64_end_to_end(name):
    model = liet.create_model(name, **SMALL).double()
    image, lidar = _inputs(1, 36, 44)  # float32 inputs follow the model's dtype
    albedo, shade = model.decompose(image, lidar if model.needs_lidar else None)
    assert albedo.dtype == shade.dtype == torch.float64
    with torch.no_grad():
        x = model.prepare_image(image.double(), lidar.double())
        c, p = model.encode("I", x)
        assert c.dtype == p.dtype == torch.float64


def test_default_config_runs_on_cpu(name):
    model = liet.create_model(name)
    image, lidar = _inputs(1, 64, 64)
    albedo, _ = model.decompose(image, lidar if model.needs_lidar else None)
    assert albedo.shape == (1, 3, 64, 64)


def test_bad_inputs_are_named():
    model = liet.create_model("liet", **SMALL)
    with pytest.raises(ValueError, match=r"image must have shape \(B, 3, H, W\), got \(3, 64, 64\)"):
        model.decompose(torch.rand(3, 64, 64))
    with pytest.raises(ValueError, match=r"got \(1, 4, 64, 64\)"):
        model.decompose(torch.rand(1, 4, 64, 64))
    with pytest.raises(TypeError, match="dtype torch.uint8"):
        model.decompose(torch.zeros(1, 3, 64, 64, dtype=torch.uint8))
    with pytest.raises(ValueError, match="lidar shape"):
        model.decompose(torch.rand(1, 3, 64, 64), torch.rand(1, 1, 32, 32))


def test_iid_li_needs_lidar():
    model = liet.create_model("iid_li", **SMALL)
    with pytest.raises(ValueError, match="needs a LiDAR intensity map"):
        model.decompose(torch.rand(1, 3, 64, 64))


def test_liet_inference_ignores_lidar_paths():
    """LIET's single-image inference uses only E_I, f_I, G_R and G_S."""
    model = liet.create_model("liet", **SMALL)
    image, _ = _inputs(1, 64, 64)
    a1, s1 = model.decompose(image)
    with torch.no_grad():
        for d in ("L",):
            for p in model.domains[d].parameters():
                p.add_(1.0)
        for p in model.domains["I"].generator.parameters():
            p.add_(1.0)
        for p in model.discriminators.parameters():
            p.add_(1.0)
    a2, s2 = model.decompose(image)
    torch.testing.assert_close(a1, a2)
    torch.testing.assert_close(s1, s2)


def test_training_api_surface():
    m = liet.create_model("liet", **SMALL)
    x_i = m.to_network(torch.rand(1, 3, 64, 64))
    x_l = m.to_network(torch.rand(1, 1, 64, 64))
    c_i, p_i = m.encode("I", x_i)
    assert c_i.shape == (1, 32, 16, 16) and p_i.shape == (1, 4, 1, 1)
    codes = m.map_style("I", p_i)
    assert list(codes) == ["R", "S", "L"]
    assert m.decode("L", c_i, codes["L"]).shape == (1, 1, 64, 64)
    c_l, p_l = m.encode("L", x_l)
    assert list(m.map_style("L", p_l)) == ["R", "S", "I"]
    maps = m.discriminate("L", x_l)
    assert [t.shape[-1] for t in maps] == [4, 2, 1]
    assert m.discriminator_names == ("R", "S", "L", "I")
    g = {id(p) for p in m.generator_parameters()}
    d = {id(p) for p in m.discriminator_parameters()}
    assert g.isdisjoint(d) and len(g) + len(d) == len(list(m.parameters()))
    with pytest.raises(KeyError, match="no discriminator for 'X'"):
        m.discriminate("X", x_l)
    with pytest.raises(AttributeError, match="no style merger"):
        m.merge_style(codes["R"], codes["S"])
    assert torch.equal(m.from_network(torch.tensor([-1.0, 1.0])), torch.tensor([0.0, 1.0]))


@pytest.mark.parametrize("dis_norm", ["none", "instance", "layer", "batch"])
def test_discriminate_many_equals_separate_calls(dis_norm):
    """Stacked or not, each input gets the maps and gradients of its own call; with a
    batch-statistics norm (batch, training mode) the inputs must not be stacked at all."""
    torch.manual_seed(0)
    m = liet.create_model("usi3d", **SMALL, dis_norm=dis_norm).double()
    xs = [(torch.rand(b, 3, 128, 128, dtype=torch.float64) * 2 - 1).requires_grad_()
          for b in (1, 2, 1)]
    many = m.discriminate_many("R", xs)
    assert len(many) == 3
    for x, maps in zip(xs, many):
        one = m.discriminate("R", x)
        assert [t.shape for t in maps] == [t.shape for t in one]
        for a, b in zip(maps, one):
            torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-12)
    # gradients w.r.t. the inputs and the weights, stacked vs separate
    loss = sum((t ** 2).mean() * (i + 1) for i, maps in enumerate(many) for t in maps)
    grads = torch.autograd.grad(loss, [*xs, *m.discriminators["R"].parameters()])
    loss1 = sum((t ** 2).mean() * (i + 1) for i, x in enumerate(xs)
                for t in m.discriminate("R", x))
    grads1 = torch.autograd.grad(loss1, [*xs, *m.discriminators["R"].parameters()])
    for a, b in zip(grads, grads1):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-12)


def test_discriminate_many_stacks_only_where_exact(monkeypatch):
    m = liet.create_model("usi3d", **SMALL)
    calls = []
    dis = m.discriminators["R"]
    orig = dis.forward
    monkeypatch.setattr(dis, "forward", lambda x: calls.append(x.shape[0]) or orig(x))
    x = torch.zeros(1, 3, 128, 128)
    m.discriminate_many("R", [x, x, x])
    assert calls == [3]  # one stacked call
    calls.clear()
    m.discriminate_many("R", [x, torch.zeros(1, 3, 64, 64)])
    assert calls == [1, 1]  # sizes differ: separate calls
    bn = liet.create_model("usi3d", **SMALL, dis_norm="batch")
    bn_dis = bn.discriminators["R"]
    bn_orig = bn_dis.forward
    monkeypatch.setattr(bn_dis, "forward", lambda x: calls.append(x.shape[0]) or bn_orig(x))
    calls.clear()
    bn.discriminate_many("R", [x, x])
    assert calls == [1, 1]  # batch statistics would mix the inputs
    calls.clear()
    bn.eval()
    bn.discriminate_many("R", [x, x])
    assert calls == [2]  # running statistics: per sample again
    with pytest.raises(KeyError, match="no discriminator for 'X'"):
        m.discriminate_many("X", [x])


def test_iid_li_prepare_image_and_densify():
    m = liet.create_model("iid_li", **SMALL)
    image, lidar = _inputs(1, 64, 64)
    mask = (lidar > 0).float()
    dense = m.densify(lidar, mask, image)
    assert dense.shape == (1, 1, 64, 64)
    torch.testing.assert_close(dense[mask.bool()], lidar[mask.bool()])
    assert dense.min() >= 0 and dense.max() <= 1
    x = m.prepare_image(image, lidar, mask)
    assert x.shape == (1, 4, 64, 64)
    c, p = m.encode("I", x)
    assert m.decode("I", c, p).shape == (1, 4, 64, 64)


def test_initialisation():
    m = liet.create_model("usi3d")
    conv = m.domains["I"].content_encoder.blocks[1].conv
    fan_in = conv.weight[0].numel()
    assert abs(conv.weight.std().item() - (2.0 / fan_in) ** 0.5) < 0.05 * (2.0 / fan_in) ** 0.5
    assert torch.count_nonzero(conv.bias) == 0
    dconv = m.discriminators["R"].scales[0].blocks[1].conv
    assert abs(dconv.weight.std().item() - 0.02) < 0.002
    gamma = m.domains["I"].generator.ups[0].norm.gamma
    assert gamma.min() >= 0 and gamma.max() < 1 and gamma.std() > 0.1


def test_models_are_deterministic_for_a_seed():
    torch.manual_seed(3)
    a = liet.create_model("usi3d", **SMALL)
    torch.manual_seed(3)
    b = liet.create_model("usi3d", **SMALL)
    for (k, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
        assert torch.equal(x, y), k
