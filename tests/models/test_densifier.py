"""The densifiers of ``liet.models.DENSIFIERS``: the nearest-return fill."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import liet
from liet.models.densifier import NearestReturnFill, nearest_return_fill
from tests.train._helpers import TINY_MODEL


def test_nearest_return_fill():
    lidar = np.zeros((5, 5), np.float32)
    mask = np.zeros((5, 5), bool)
    lidar[0, 0], mask[0, 0] = 0.2, True
    lidar[4, 4], mask[4, 4] = 0.8, True
    out = nearest_return_fill(lidar, mask)
    assert out[1, 0] == pytest.approx(0.2) and out[3, 4] == pytest.approx(0.8)
    assert out[0, 0] == pytest.approx(0.2) and out[4, 4] == pytest.approx(0.8)
    assert (nearest_return_fill(lidar, np.zeros_like(mask)) == 0.5).all()
    lidar[0, 0] = 0.0
    assert nearest_return_fill(lidar, mask)[0, 1] == pytest.approx(1e-3)  # the floor
    assert nearest_return_fill(lidar, mask, floor=0.0)[0, 1] == 0.0


def test_nearest_densifier_fills_each_image_of_a_batch_from_its_own_returns():
    mask = torch.zeros(2, 1, 4, 6)
    lidar = torch.zeros(2, 1, 4, 6)
    mask[0, 0, 0, 0], lidar[0, 0, 0, 0] = 1, 0.3
    mask[1, 0, 3, 5], lidar[1, 0, 3, 5] = 1, 0.7
    out = NearestReturnFill()(lidar.double(), mask, torch.rand(2, 3, 4, 6))
    assert out.shape == (2, 1, 4, 6) and out.dtype == torch.float64
    assert torch.allclose(out[0], torch.full_like(out[0], 0.3))
    assert torch.allclose(out[1], torch.full_like(out[1], 0.7))


def test_iid_li_with_the_nearest_densifier_has_no_densifier_parameters():
    opts = {k: v for k, v in TINY_MODEL.items() if k != "densifier_width"}
    model = liet.create_model("iid_li", densifier="nearest", **opts)
    unet = liet.create_model("iid_li", **TINY_MODEL)
    assert sum(p.numel() for p in model.densifier.parameters()) == 0
    n_unet = sum(p.numel() for p in unet.densifier.parameters())
    assert sum(p.numel() for p in unet.parameters()) - sum(p.numel() for p in model.parameters()) == n_unet
    lidar = torch.zeros(1, 1, 32, 32)
    mask = torch.zeros_like(lidar)
    lidar[..., 5, 7], mask[..., 5, 7] = 0.4, 1
    dense = model.densify(lidar, mask, torch.rand(1, 3, 32, 32))
    assert torch.allclose(dense, torch.full_like(dense, 0.4))
    albedo, shade = model.decompose(torch.rand(1, 3, 32, 32), lidar, mask)
    assert albedo.shape == shade.shape == (1, 3, 32, 32)


def test_a_preset_takes_the_nearest_densifier_from_the_command_line(capsys):
    """The quick preset names densifier_width (an option of unet): swapping the densifier on
    the command line drops it with a warning, and a real typo is still an error."""
    from liet.train import get_method
    from liet.train.config import ConfigError

    method = get_method("iid_li")
    cfg = method.load_config(method.preset_path("quick"), ["model.densifier=nearest"])
    assert ("model.densifier_width is an option of densifier 'unet', which this config does not "
            "use: ignored") in capsys.readouterr().err
    assert cfg.model.densifier == "nearest" and not hasattr(cfg.model, "densifier_width")
    with pytest.raises(ConfigError, match="unknown config key 'model.densifier_widht'"):
        method.load_config(method.preset_path("quick"), ["model.densifier_widht=8"])
