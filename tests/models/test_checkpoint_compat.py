"""Checkpoints saved by earlier liet versions still load and compute the same numbers."""

from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

import liet

DATA = Path(__file__).parent / "data" / "checkpoints_v0_1"


@pytest.fixture(scope="module")
def expected():
    return load_file(str(DATA / "expected.safetensors"))


@pytest.mark.parametrize("name", ["usi3d", "iid_li", "liet"])
def test_v0_1_checkpoints_load_and_compute_the_same(name, expected):
    model = liet.load_model(DATA / f"{name}.safetensors")
    assert model.config["name"] == name and model.config["n_downsample"] == 1
    image, lidar, mask = expected["image"], expected["lidar"], expected["mask"]
    albedo, shade = model.decompose(image, lidar if model.needs_lidar else None,
                                    mask if model.needs_lidar else None)
    torch.testing.assert_close(albedo, expected[f"{name}.albedo"], rtol=0, atol=1e-6)
    torch.testing.assert_close(shade, expected[f"{name}.shade"], rtol=0, atol=1e-6)
    with torch.no_grad():
        d = model.discriminate("R", model.to_network(albedo))[0]
    torch.testing.assert_close(d, expected[f"{name}.discriminate_R"], rtol=0, atol=1e-6)
