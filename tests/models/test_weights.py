"""safetensors weights: round trip, metadata, tied weights, clear errors, never pickle."""

import json

import pytest
import torch
from safetensors import safe_open
from safetensors.torch import save_file

import liet
from liet.models import MODELS, IntrinsicModel, ModelConfig, WeightsError
from liet.models.zoo import USI3D_ARCH

SMALL = dict(dim=8, style_dim=4, mlp_dim=16, n_layer=3)


@pytest.mark.parametrize("name", ["usi3d", "iid_li", "liet"])
def test_round_trip(tmp_path, name):
    model = liet.create_model(name, **SMALL)
    path = tmp_path / f"{name}.safetensors"
    liet.save_model(model, path)
    with safe_open(str(path), "pt") as f:
        meta = f.metadata()
    assert meta["liet_architecture"] == name
    assert json.loads(meta["liet_config"])["dim"] == 8
    assert meta["liet_version"] == liet.__version__
    loaded = liet.load_model(path)
    assert type(loaded) is type(model) and loaded.config == model.config
    for (k, a), (k2, b) in zip(model.state_dict().items(), loaded.state_dict().items()):
        assert k == k2 and torch.equal(a, b), k
    image = torch.rand(1, 3, 64, 64)
    lidar = torch.rand(1, 1, 64, 64)
    kw = {"lidar": lidar} if model.needs_lidar else {}
    torch.testing.assert_close(model.decompose(image, **kw)[0], loaded.decompose(image, **kw)[0])


def test_tied_weights_survive(tmp_path):
    @MODELS.register(name="_tied_usi3d")
    def _tied(**kw):
        m = IntrinsicModel("_tied_usi3d", USI3D_ARCH, ModelConfig.from_overrides("t", kw))
        # tie the albedo and shade generators' output convolutions
        m.domains["S"].generator.out.conv.weight = m.domains["R"].generator.out.conv.weight
        return m

    try:
        model = MODELS.build("_tied_usi3d", **SMALL)
        path = tmp_path / "tied.safetensors"
        liet.save_model(model, path)
        with safe_open(str(path), "pt") as f:
            keys = set(f.keys())
            aliases = json.loads(f.metadata()["liet_aliases"])
        assert "domains.S.generator.out.conv.weight" not in keys
        assert aliases == {"domains.S.generator.out.conv.weight": "domains.R.generator.out.conv.weight"}
        loaded = liet.load_model(path)
        r = loaded.domains["R"].generator.out.conv.weight
        s = loaded.domains["S"].generator.out.conv.weight
        assert r is s and torch.equal(r, model.domains["R"].generator.out.conv.weight)
    finally:
        MODELS._builders.pop("_tied_usi3d")


def test_map_location_and_dtype(tmp_path):
    model = liet.create_model("usi3d", **SMALL).double()
    path = tmp_path / "m.safetensors"
    liet.save_model(model, path)
    loaded = liet.load_model(path, map_location="cpu")
    assert next(loaded.parameters()).device.type == "cpu"


def test_not_a_safetensors_file(tmp_path):
    bad = tmp_path / "model.safetensors"
    bad.write_bytes(b"this is not a safetensors file at all")
    with pytest.raises(WeightsError, match="not a readable safetensors file"):
        liet.load_model(bad)
    with pytest.raises(FileNotFoundError, match="no weights file"):
        liet.load_model(tmp_path / "missing.safetensors")


def test_pickle_is_never_loaded(tmp_path):
    path = tmp_path / "model.pt"
    torch.save({"a": torch.zeros(1)}, path)
    with pytest.raises(WeightsError):
        liet.load_model(path)


def test_no_liet_metadata(tmp_path):
    path = tmp_path / "plain.safetensors"
    save_file({"w": torch.zeros(2)}, str(path))
    with pytest.raises(WeightsError, match="no liet metadata"):
        liet.load_model(path)


def test_unknown_architecture(tmp_path):
    path = tmp_path / "x.safetensors"
    save_file({"w": torch.zeros(2)}, str(path),
              metadata={"liet_architecture": "resnet9000", "liet_config": "{}"})
    with pytest.raises(WeightsError, match="unknown architecture 'resnet9000'.*usi3d"):
        liet.load_model(path)


def test_shape_mismatch_names_key_and_shapes(tmp_path):
    model = liet.create_model("usi3d", **SMALL)
    path = tmp_path / "m.safetensors"
    liet.save_model(model, path)
    with safe_open(str(path), "pt") as f:
        tensors = {k: f.get_tensor(k) for k in f.keys()}
        meta = f.metadata()
    key = "domains.I.style_encoder.head.weight"
    tensors[key] = torch.zeros(5, 32, 1, 1)
    save_file(tensors, str(path), metadata=meta)
    with pytest.raises(WeightsError, match=rf"{key}.*\(5, 32, 1, 1\).*\(4, 32, 1, 1\)"):
        liet.load_model(path)


def test_missing_keys_are_reported(tmp_path):
    model = liet.create_model("usi3d", **SMALL)
    path = tmp_path / "m.safetensors"
    liet.save_model(model, path)
    with safe_open(str(path), "pt") as f:
        tensors = {k: f.get_tensor(k) for k in f.keys() if "merger" not in k}
        meta = f.metadata()
    save_file(tensors, str(path), metadata=meta)
    with pytest.raises(WeightsError, match="missing .*merger"):
        liet.load_model(path)


def test_ddp_prefix_is_stripped(tmp_path):
    from torch import nn

    class Wrapper(nn.Module):
        def __init__(self, m):
            super().__init__()
            self.module = m
            self.config = m.config

    model = liet.create_model("usi3d", **SMALL)
    path = tmp_path / "w.safetensors"
    liet.save_model(Wrapper(model), path)
    loaded = liet.load_model(path)
    assert torch.equal(loaded.merger.mlp.layers[0].weight, model.merger.mlp.layers[0].weight)
