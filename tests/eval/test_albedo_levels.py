"""benchmarks/albedo_levels.py: the brightness of LIET's two albedos against the truth."""

from __future__ import annotations

import pytest
import torch

import liet
from liet.data import ensure_synthetic_dataset
from tests.train._helpers import TINY_MODEL


@pytest.fixture(scope="module")
def shadowed(tmp_path_factory):
    """A small embedded dataset whose test images have observed points in and out of shadow."""
    root = tmp_path_factory.mktemp("levels") / "ideal"
    return ensure_synthetic_dataset(root, lidar="ideal", n_train=1, n_test=3, n_domain=1,
                                    height=64, width=80, progress=False)


def test_albedo_levels_measure_each_path_in_light_and_in_shadow(shadowed):
    """The truth scores 1 in both regions; the truth at half its brightness 0.5; an albedo
    darkened inside the cast shadows only (a shadow left in the albedo) 1 in light and its
    factor in shadow; each named albedo is measured on its own."""
    from benchmarks.albedo_levels import albedo_levels

    def albedos_of(item):
        truth = item["albedo"]
        in_shadow = torch.where(item["shadow"] > 0, 0.4, 1.0)
        return {"truth": truth, "half": truth * 0.5, "shadowed": truth * in_shadow}

    levels = albedo_levels(shadowed, albedos_of)
    assert set(levels) == {"truth", "half", "shadowed"}
    assert levels["truth"]["lit"] == pytest.approx(1.0, abs=1e-4)
    assert levels["truth"]["shadow"] == pytest.approx(1.0, abs=1e-4)
    assert levels["half"]["lit"] == pytest.approx(0.5, abs=1e-3)
    assert levels["half"]["shadow"] == pytest.approx(0.5, abs=1e-3)
    assert levels["shadowed"]["lit"] == pytest.approx(1.0, abs=1e-4)
    assert levels["shadowed"]["shadow"] == pytest.approx(0.4, abs=1e-3)
    assert levels["truth"]["images"] >= 2
    assert albedo_levels(shadowed, albedos_of, every=2)["truth"]["images"] < levels["truth"]["images"]


def test_albedo_levels_errors_name_what_is_wrong(shadowed, tmp_path):
    from benchmarks.albedo_levels import albedo_levels

    with pytest.raises(ValueError, match="every must be >= 1"):
        albedo_levels(shadowed, lambda item: {}, every=0)
    with pytest.raises(ValueError, match=r"albedo 'small' has shape \(3, 8, 8\), expected \(3, 64, 80\)"):
        albedo_levels(shadowed, lambda item: {"small": torch.zeros(3, 8, 8)})
    import shutil

    bare = tmp_path / "no_shadow"
    shutil.copytree(shadowed, bare)
    shutil.rmtree(bare / "shadow")
    with pytest.raises(ValueError, match="has no ground-truth shadow"):
        albedo_levels(bare, lambda item: {})


def test_albedo_levels_cli_measures_both_paths_of_liet_and_one_of_usi3d(shadowed, tmp_path, capsys):
    from benchmarks.albedo_levels import main

    tiny = {k: v for k, v in TINY_MODEL.items() if k != "densifier_width"}
    paths = []
    for name in ("liet", "usi3d"):
        paths.append(tmp_path / f"{name}.safetensors")
        liet.save_model(liet.create_model(name, **tiny), paths[-1])
    assert main([str(shadowed), *map(str, paths)]) == 0
    rows = {line.split(" | ")[0][2:]: line.split(" | ")[1:]
            for line in capsys.readouterr().out.splitlines() if line.startswith(f"| {tmp_path}")}
    liet_cells, usi3d_cells = rows[str(paths[0])], rows[str(paths[1])]
    assert all(float(c) > 0 for c in liet_cells[:4])  # x_RI and x_RL, light and shadow
    assert usi3d_cells[2:4] == ["–", "–"] and float(usi3d_cells[0]) > 0  # no LiDAR path
