"""DecompositionModel.decompose names the minimum image size instead of a padding error."""

from __future__ import annotations

import pytest
import torch

import liet
from liet.models.base import DecompositionModel

TINY = dict(dim=8, style_dim=4, mlp_dim=16, n_layer=3)


@pytest.fixture(autouse=True)
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.mark.parametrize("name", ["liet", "usi3d", "iid_li"])
def test_learned_models_reject_tiny_images_by_name(name):
    model = liet.create_model(name, **TINY)
    for h, w in ((1, 1), (3, 5), (100, 12)):
        image = torch.rand(1, 3, h, w)
        lidar = torch.rand(1, 1, h, w) if model.needs_lidar else None
        with pytest.raises(ValueError) as err:
            model.decompose(image, lidar)
        assert str(err.value) == (
            f"image of {h} x {w} pixels is too small for model {name!r}: H and W must each be "
            "at least 13 (the networks need 16 x 16 after padding to a multiple of 4)")
    assert model.minimum_size() == 16
    for h, w in ((13, 13), (16, 100)):  # the stated minimum works
        lidar = torch.rand(1, 1, h, w) if model.needs_lidar else None
        albedo, _ = model.decompose(torch.rand(1, 3, h, w), lidar)
        assert albedo.shape == (1, 3, h, w)


def test_baselines_take_any_size():
    for name in ("retinex", "baseline_r"):
        albedo, shade = liet.create_model(name).decompose(torch.rand(1, 3, 1, 1))
        assert albedo.shape == shade.shape == (1, 3, 1, 1)


class _Declared(DecompositionModel):
    size_multiple, min_size = 4, 8

    def __init__(self):
        super().__init__()
        self.calls = 0

    def _decompose(self, image, lidar, mask):
        self.calls += 1
        return image, torch.ones_like(image)


def test_a_declared_minimum_is_checked_before_running():
    model = _Declared()
    with pytest.raises(ValueError, match="image of 4 x 9 pixels is too small for _Declared: "
                                         r"H and W must each be at least 5 \(.*8 x 8"):
        model.decompose(torch.rand(2, 3, 4, 9))
    assert model.calls == 0
    assert model.decompose(torch.rand(1, 3, 5, 5))[0].shape == (1, 3, 5, 5)


def test_other_failures_keep_their_own_error():
    class Broken(DecompositionModel):
        size_multiple = 4

        def _decompose(self, image, lidar, mask):
            raise RuntimeError("something else went wrong")

    with pytest.raises(RuntimeError, match="something else went wrong"):
        Broken().decompose(torch.rand(1, 3, 3, 3))
