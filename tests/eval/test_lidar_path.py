"""LiDAR-path diagnostics (liet.eval.lidar_path) on constructed cases."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
import torch
from torch import nn

import liet
from liet.eval.lidar_path import (
    LidarFillAlbedo,
    LidarPathAlbedo,
    has_lidar_path,
    lidar_path_diagnostics,
    lidar_path_warnings,
    rank_correlation,
)
from tests.train._helpers import TINY_MODEL, tiny_dataset


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return tiny_dataset(tmp_path_factory)


class IdentityPaths(nn.Module):
    """A stand-in model with a LiDAR path whose albedo is the intensity itself (or 1 - it):
    content = the network-space input, decode("R") returns it as three gray channels."""

    def __init__(self, invert: bool) -> None:
        super().__init__()
        self.invert = invert
        self.domains = {"I": None, "L": None, "R": None, "S": None}
        self.arch = SimpleNamespace(mappings={"I": ("R", "S", "L"), "L": ("R", "S", "I")})
        self.size_multiple = 1
        self.anchor = nn.Parameter(torch.zeros(()))  # a parameter for dtype / device

    to_network = staticmethod(lambda x: x * 2 - 1)
    from_network = staticmethod(lambda y: (y + 1) / 2)

    def prepare_image(self, image, lidar=None, mask=None):
        return self.to_network(image)

    def encode(self, domain, x):
        gray = x.mean(1, keepdim=True)
        return gray, torch.zeros(x.shape[0], 2, 1, 1)

    def map_style(self, source, style):
        return {"R": style, "S": style, "I": style, "L": style}

    def decode(self, domain, content, style):
        y = -content if (self.invert and domain == "R") else content
        return y.expand(-1, 3, -1, -1)


def test_rank_correlation_constructed():
    g = torch.Generator().manual_seed(0)
    a = torch.rand(16, 16, generator=g)
    mask = torch.rand(16, 16, generator=g) > 0.5
    garbage = torch.where(mask, a, torch.rand(16, 16, generator=g) * 100)
    assert rank_correlation(a, garbage, mask) == pytest.approx(1.0)
    assert rank_correlation(a, 1 - a, mask) == pytest.approx(-1.0)
    assert rank_correlation(a, a**3, mask) == pytest.approx(1.0)  # ranks, not values
    assert math.isnan(rank_correlation(a, a, torch.zeros(16, 16)))
    assert math.isnan(rank_correlation(torch.ones(16, 16), a, mask))


def test_has_lidar_path():
    assert has_lidar_path(liet.create_model("liet", **TINY_MODEL))
    assert not has_lidar_path(liet.create_model("usi3d", **TINY_MODEL))
    assert not has_lidar_path(liet.create_model("iid_li", **TINY_MODEL))
    with pytest.raises(ValueError, match="no LiDAR-encoder path"):
        LidarPathAlbedo(liet.create_model("usi3d", **TINY_MODEL))


@pytest.mark.parametrize("invert", [False, True])
def test_diagnostics_see_an_inverted_path(data, invert):
    figures = lidar_path_diagnostics(IdentityPaths(invert), data, "test")
    r = figures["lidar_path/rank_corr"]
    assert r == pytest.approx(-1.0 if invert else 1.0, abs=1e-6)
    assert figures["lidar_path/inverted_share"] == (1.0 if invert else 0.0)
    # the faithful path *is* the intensity: its albedo scores like the intensity itself
    # (up to the fill between the points); the inverted one scores differently
    for key in ("lidar_path/all/whdr", "lidar_fill/all/whdr", "lidar_path/aa"):
        assert math.isfinite(figures[key])
    warnings = lidar_path_warnings(figures)
    assert any("inverted LiDAR path" in w for w in warnings) == invert


def test_lidar_fill_albedo_is_the_filled_intensity():
    lidar = torch.zeros(1, 1, 4, 4)
    lidar[0, 0, 0, 0], lidar[0, 0, 3, 3] = 0.25, 0.75
    image = torch.full((1, 3, 4, 4), 0.5)
    albedo, shade = LidarFillAlbedo().decompose(image, lidar)
    assert albedo.shape == (1, 3, 4, 4)
    assert albedo[0, :, 0, 1].tolist() == pytest.approx([0.25] * 3)
    assert albedo[0, :, 3, 2].tolist() == pytest.approx([0.75] * 3)
    assert torch.allclose(shade, (image / albedo).clamp(0, 1))


def test_warnings_name_the_figure():
    assert lidar_path_warnings({"lidar_path/rank_corr": 0.9}) == []
    w = lidar_path_warnings({"lidar_path/rank_corr": 0.05})
    assert len(w) == 1 and "uninformative" in w[0] and "rank_corr +0.05" in w[0]
    w = lidar_path_warnings({"lidar_path/rank_corr": -0.6})
    assert len(w) == 1 and "inverted" in w[0] and "loss.anchor" in w[0]
    w = lidar_path_warnings({"lidar_fill/balanced/whdr": 0.57, "lidar_path/balanced/whdr": 0.65})
    assert len(w) == 2 and "0.650" in w[0] and "0.570" in w[1]
    hist = [(250, 0.10), (500, 0.09)]
    assert lidar_path_warnings({"lidar_path/aa": 0.08}, hist) == []
    w = lidar_path_warnings({"lidar_path/aa": 0.12}, hist)
    assert len(w) == 1 and "has not fallen" in w[0] and "step 250" in w[0]
    assert lidar_path_warnings({"lidar_path/aa": 0.12}, hist[:1]) == []  # too early to tell


def test_real_liet_model_diagnostics(data):
    model = liet.create_model("liet", **TINY_MODEL)
    figures = lidar_path_diagnostics(model, data, "test", fill=False)
    assert -1.0 <= figures["lidar_path/rank_corr"] <= 1.0
    assert "lidar_path/shadow_leakage" in figures
    assert not any(k.startswith("lidar_fill/") for k in figures)
    assert model.training  # the mode is restored


def test_liet_eval_reports_the_lidar_path_of_a_liet_checkpoint(data, tmp_path, capsys,
                                                                monkeypatch):
    import liet.eval._cli as eval_cli
    from liet.cli import main

    seen = []
    real = eval_cli.lidar_path_warnings
    monkeypatch.setattr(eval_cli, "lidar_path_warnings",
                        lambda figures: seen.append(real(figures)) or ["TEST WARNING", *seen[-1]])

    ckpt = tmp_path / "liet.safetensors"
    liet.save_model(liet.create_model("liet", **TINY_MODEL), ckpt)
    out = tmp_path / "r.json"
    rc = main(["eval", "--checkpoint", str(ckpt), "--model", "retinex", "--data", str(data),
               "--device", "cpu", "--json", str(out), "--no-progress"])
    assert rc == 0
    import json

    rows = json.loads(out.read_text())
    liet_row = next(v for k, v in rows.items() if "liet" in k)
    retinex_row = rows["retinex"]
    for key in ("lidar_path/rank_corr", "lidar_path/balanced/whdr", "lidar_fill/balanced/whdr"):
        assert key in liet_row and key not in retinex_row
    err = capsys.readouterr().err
    assert len(seen) == 1  # once, for the LIET row only
    for warning in ["TEST WARNING", *seen[0]]:
        assert f"warning: {warning}" in err


def test_rank_ceiling_of_the_ideal_sensor(tmp_path, capsys):
    """benchmarks/rank_ceiling.py: with the ideal sensor the unblurred true albedo orders the
    points like the intensity (~1), and blurring it loses rank correlation."""
    from benchmarks.rank_ceiling import main, rank_ceiling
    from liet.data import ensure_synthetic_dataset

    root = ensure_synthetic_dataset(tmp_path / "ideal", n_train=1, n_test=2, n_domain=1,
                                    height=64, width=80, progress=False, lidar="ideal")
    figures = rank_ceiling(root, (0, 2, 6))
    assert figures[0][0] > 0.95 and figures[0][1] > 0.9
    assert figures[0][0] > figures[2][0] > figures[6][0]
    assert main([str(root), "--sigmas", "0,2"]) == 0
    out = capsys.readouterr().out
    assert f"| 0 px | {figures[0][0]:.3f} |" in out and "| 2 px |" in out
    with pytest.raises(ValueError, match="sigmas must be >= 0"):
        rank_ceiling(root, (-1,))
