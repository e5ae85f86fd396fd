import pytest
import torch
from safetensors.torch import save_file
from torch import nn
from torch.autograd import gradcheck

import liet.losses.perceptual as perceptual
from liet.losses import PerceptualLoss
from liet.losses.functional import perceptual_loss

SHALLOW = ("relu1_2", "relu2_2")  # features[:9]: small files, fast tests
IMAGENET_STD = torch.tensor([0.229, 0.224, 0.225]).reshape(1, 3, 1, 1)


@pytest.fixture(autouse=True)
def _no_env_weights(monkeypatch):
    monkeypatch.delenv(perceptual.WEIGHTS_ENV_VAR, raising=False)


def save_weights(path, state):
    if path.suffix == ".safetensors":
        save_file({k: v.contiguous() for k, v in state.items()}, str(path))
    else:
        torch.save(state, path)
    return path


def renamed(state, fmt):
    if fmt == "torchvision":  # vgg19().state_dict(): features.N.* plus the classifier
        out = {f"features.{k}": v for k, v in state.items()}
        out["classifier.6.bias"] = torch.zeros(1000)
        return out
    if fmt == "timm_features_only":  # features_only=True: features_N.*
        return {f"features_{k}": v for k, v in state.items()}
    if fmt == "ddp_compiled":
        return {f"module._orig_mod.features.{k}": v for k, v in state.items()}
    raise AssertionError(fmt)


def test_layer_names_follow_vgg19_indices():
    assert len(perceptual.VGG19_LAYERS) == 37
    indices = [perceptual.VGG19_LAYERS.index(n) for n in perceptual.DEFAULT_LAYERS]
    assert indices == [3, 8, 17, 26, 35]
    assert perceptual.VGG19_LAYERS[36] == "pool5"


def test_only_the_needed_layers_are_built():
    assert len(PerceptualLoss(SHALLOW, pretrained=False).backbone) == 9
    assert len(PerceptualLoss(("conv1_1",), pretrained=False).backbone) == 1
    backbone = PerceptualLoss(pretrained=False).backbone
    assert len(backbone) == 36
    convs = [m for m in backbone if isinstance(m, nn.Conv2d)]
    assert len(convs) == 16 and convs[-1].weight.shape == (512, 512, 3, 3)


def test_value_by_hand_with_an_identity_first_conv(tmp_path):
    """conv1_1 that copies the normalised RGB channels: checks normalisation and the L1 mean."""
    weight = torch.zeros(64, 3, 3, 3)
    for c in range(3):
        weight[c, c, 1, 1] = 1.0
    path = save_weights(
        tmp_path / "conv1_1.pth", {"features.0.weight": weight, "features.0.bias": torch.zeros(64)}
    )
    loss = PerceptualLoss(("conv1_1",), weights=path)
    x, y = torch.rand(2, 3, 5, 5), torch.rand(2, 3, 5, 5)
    expected = ((x - y).abs() / IMAGENET_STD).sum(dim=1).mean() / 64
    torch.testing.assert_close(loss(x, y), expected)
    mse = PerceptualLoss(("conv1_1",), weights=path, distance="mse")
    torch.testing.assert_close(mse(x, y), ((x - y) / IMAGENET_STD).square().sum(1).mean() / 64)


@pytest.mark.parametrize(
    "fmt, suffix",
    [("torchvision", ".pth"), ("timm_features_only", ".safetensors"), ("ddp_compiled", ".pt")],
)
def test_loads_weights_in_both_key_formats(tmp_path, fmt, suffix):
    source = PerceptualLoss(SHALLOW, pretrained=False)
    state = source.backbone.state_dict()
    path = save_weights(tmp_path / f"vgg{suffix}", renamed(state, fmt))
    loaded = PerceptualLoss(SHALLOW, weights=path)
    assert loaded.backbone is not source.backbone
    assert loaded.weights_path == str(path.resolve())
    x = torch.rand(1, 3, 16, 16)
    for name, feature in source.features(x).items():
        torch.testing.assert_close(loaded.features(x)[name], feature, rtol=0, atol=0)
    # the file's values are really used
    doubled = {k: 2 * v for k, v in renamed(state, fmt).items()}
    other = PerceptualLoss(SHALLOW, weights=save_weights(tmp_path / f"x2{suffix}", doubled))
    assert not torch.allclose(other.features(x)["relu1_2"], source.features(x)["relu1_2"])


def test_weights_from_the_environment_variable(tmp_path, monkeypatch):
    source = PerceptualLoss(SHALLOW, pretrained=False)
    path = save_weights(tmp_path / "env.pth", renamed(source.backbone.state_dict(), "torchvision"))
    monkeypatch.setenv(perceptual.WEIGHTS_ENV_VAR, str(path))
    assert PerceptualLoss(SHALLOW).weights_path == str(path.resolve())


def test_pretrained_without_weights_says_how_to_supply_them():
    with pytest.raises(FileNotFoundError, match="LIET_VGG19_WEIGHTS") as info:
        PerceptualLoss()
    assert "weights=" in str(info.value) and "vgg19-dcbb9e9d.pth" in str(info.value)
    with pytest.raises(FileNotFoundError, match="LIET_VGG19_WEIGHTS"):
        perceptual_loss(torch.rand(1, 3, 16, 16), torch.rand(1, 3, 16, 16))


def test_missing_file_fails_clearly(tmp_path, monkeypatch):
    missing = tmp_path / "nope.pth"
    with pytest.raises(FileNotFoundError, match=r"not found: .*nope\.pth.*LIET_VGG19_WEIGHTS"):
        PerceptualLoss(weights=missing)
    monkeypatch.setenv(perceptual.WEIGHTS_ENV_VAR, str(missing))
    with pytest.raises(FileNotFoundError, match=r"nope\.pth"):
        PerceptualLoss()


def test_bad_weights_files(tmp_path):
    source = PerceptualLoss(SHALLOW, pretrained=False).backbone.state_dict()
    partial = {f"features.{k}": v for k, v in source.items() if not k.startswith("7.")}
    with pytest.raises(ValueError, match=r"lacks VGG-19 weights \['7.weight', '7.bias'\]"):
        PerceptualLoss(SHALLOW, weights=save_weights(tmp_path / "partial.pth", partial))
    wrong = {f"features.{k}": v for k, v in source.items()}
    wrong["features.5.weight"] = torch.zeros(128, 64, 1, 1)
    with pytest.raises(ValueError, match=r"'5.weight' has shape \(128, 64, 1, 1\)"):
        PerceptualLoss(SHALLOW, weights=save_weights(tmp_path / "wrong.pth", wrong))
    with pytest.raises(ValueError, match="unsupported"):
        PerceptualLoss(SHALLOW, weights=save_weights(tmp_path / "w.npz", {}))


class NotATensor:
    pass


def test_pickled_objects_are_refused(tmp_path):
    path = tmp_path / "evil.pth"
    torch.save({"features.0.weight": torch.zeros(1), "payload": NotATensor()}, path)
    with pytest.raises(ValueError, match="weights_only"):
        PerceptualLoss(("conv1_1",), weights=path)


def test_contradictory_options():
    with pytest.raises(ValueError, match="pretrained=False"):
        PerceptualLoss(weights="x.pth", pretrained=False)


def test_gradient_reaches_the_input_but_not_the_backbone():
    loss = PerceptualLoss(SHALLOW, pretrained=False)
    x = torch.rand(1, 3, 16, 16, requires_grad=True)
    loss(x, torch.rand(1, 3, 16, 16)).backward()
    assert x.grad is not None and x.grad.abs().sum() > 0
    assert all(not p.requires_grad and p.grad is None for p in loss.backbone.parameters())
    loss.train()
    assert not loss.backbone.training


def test_not_in_state_dict_or_parameters():
    class Model(nn.Module):
        def __init__(self):
            super().__init__()
            self.conv = nn.Conv2d(3, 3, 1)
            self.vgg = PerceptualLoss(SHALLOW, pretrained=False)

    model = Model()
    assert set(model.state_dict()) == {"conv.weight", "conv.bias"}
    assert len(list(model.parameters())) == 2
    assert model.vgg.state_dict() == {} and list(model.vgg.parameters()) == []


def test_backbone_is_shared_and_follows_the_input_dtype():
    a, b = PerceptualLoss(SHALLOW, pretrained=False), PerceptualLoss(SHALLOW, pretrained=False)
    assert a.backbone is b.backbone
    a.double()  # nothing to move; the backbone follows the input
    feats = a.features(torch.rand(1, 3, 8, 8, dtype=torch.float64))
    assert feats["relu2_2"].dtype == torch.float64 and feats["relu2_2"].shape == (1, 128, 4, 4)


def test_gradcheck_float64():
    loss = PerceptualLoss(SHALLOW, pretrained=False).double()
    x = torch.rand(1, 3, 2, 3, dtype=torch.float64, requires_grad=True)
    y = torch.rand(1, 3, 2, 3, dtype=torch.float64)
    assert gradcheck(lambda a: loss(a, y), (x,), atol=1e-5)


def test_default_layers_on_a_small_image():
    loss = PerceptualLoss(pretrained=False)
    x = torch.rand(1, 3, 32, 32)
    assert loss(x, x).item() == 0.0
    assert loss(x, x.flip(-1)).item() > 0.0
    assert list(loss.features(x)) == list(perceptual.DEFAULT_LAYERS)


def test_reductions_layer_weights_and_function():
    x, y = torch.rand(2, 3, 16, 16), torch.rand(2, 3, 16, 16)
    mean = PerceptualLoss(SHALLOW, pretrained=False)(x, y)
    none = PerceptualLoss(SHALLOW, pretrained=False, reduction="none")(x, y)
    assert none.shape == (2,)
    torch.testing.assert_close(none.mean(), mean)
    feats = PerceptualLoss(SHALLOW, pretrained=False).features
    fx, fy = feats(x), feats(y)
    total = sum((fx[n] - fy[n]).abs().sum() for n in SHALLOW)
    torch.testing.assert_close(
        PerceptualLoss(SHALLOW, pretrained=False, reduction="sum")(x, y), total
    )
    weighted = PerceptualLoss(SHALLOW, layer_weights=(2.0, 0.0), pretrained=False)(x, y)
    torch.testing.assert_close(weighted, 2.0 * (fx["relu1_2"] - fy["relu1_2"]).abs().mean())
    torch.testing.assert_close(perceptual_loss(x, y, SHALLOW, pretrained=False), mean)


def test_invalid_inputs():
    loss = PerceptualLoss(pretrained=False)
    with pytest.raises(ValueError, match=r"\(B, 3, H, W\), got \(1, 1, 32, 32\)"):
        loss(torch.rand(1, 1, 32, 32), torch.rand(1, 1, 32, 32))
    with pytest.raises(ValueError, match=r"\(1, 3, 8, 32\) is too small .* relu5_4.* 16"):
        loss(torch.rand(1, 3, 8, 32), torch.rand(1, 3, 8, 32))
    with pytest.raises(ValueError, match=r"\(1, 3, 32, 32\) and \(2, 3, 32, 32\)"):
        loss(torch.rand(1, 3, 32, 32), torch.rand(2, 3, 32, 32))
    with pytest.raises(ValueError, match="unknown VGG-19 layers"):
        PerceptualLoss(("relu6_1",), pretrained=False)
    with pytest.raises(ValueError, match="one weight per layer"):
        PerceptualLoss(SHALLOW, layer_weights=(1.0,), pretrained=False)
    with pytest.raises(ValueError, match="distance"):
        PerceptualLoss(SHALLOW, pretrained=False, distance="l3")


def test_backbone_built_under_inference_mode_still_trains():
    perceptual.clear_backbone_cache()
    with torch.inference_mode():
        loss = PerceptualLoss(("relu2_1",), pretrained=False)
        assert loss(torch.rand(1, 3, 8, 8), torch.rand(1, 3, 8, 8)).item() > 0
    x = torch.rand(1, 3, 8, 8, requires_grad=True)
    loss(x, torch.rand(1, 3, 8, 8)).backward()
    assert x.grad is not None


def test_constant_target_takes_the_no_graph_path_with_the_same_gradient():
    """A target without gradients is encoded under no_grad (the backward pass skips it);
    value and prediction gradient equal those of the batched path taken when it has them."""
    torch.manual_seed(0)
    loss = PerceptualLoss(layers=SHALLOW, pretrained=False).double()
    pred = torch.rand(2, 3, 16, 16, dtype=torch.float64, requires_grad=True)
    target = torch.rand(2, 3, 16, 16, dtype=torch.float64)
    v_const = loss(pred, target)
    (g_const,) = torch.autograd.grad(v_const, pred)
    target_g = target.clone().requires_grad_(True)
    v_both = loss(pred, target_g)
    g_pred, g_target = torch.autograd.grad(v_both, (pred, target_g))
    torch.testing.assert_close(v_const, v_both)
    torch.testing.assert_close(g_const, g_pred)
    assert g_target.abs().sum() > 0
    # nothing of the target's encoding is kept for backward on the constant path
    seen = []

    def pack(t):
        if t.dim() == 4 and t.shape[-1] >= 8:  # activations, not the 3x3 weights
            seen.append(t.shape[0])
        return t

    with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        loss(pred, target)
    assert seen and all(n == 2 for n in seen), "no batched (4-image) activation is saved"
