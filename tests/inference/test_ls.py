"""``liet ls``: models with parameter counts, parts, recipes and presets."""

from __future__ import annotations

from pathlib import Path

import liet
from liet.cli import main
from liet.inference.listing import format_listing, list_recipes, model_info


def test_cli_ls_lists_models_and_parts(capsys):
    assert main(["ls"]) == 0
    out = capsys.readouterr().out
    for name in ("usi3d", "liet", "iid_li"):
        assert f"  {name} " in out
    assert "93,674,710" in out  # LIET at its default config
    assert "62,102,351" in out  # USI3D
    iid_line = next(line for line in out.splitlines() if line.strip().startswith("iid_li"))
    assert "yes" in iid_line  # needs LiDAR
    for kind, names in liet.models.list_parts().items():
        assert kind in out and all(n in out for n in names)
    assert "recipes" in out


def test_model_info_baseline_and_learned():
    info = model_info("usi3d")
    assert info.learned and info.parameters == 62_102_351 and not info.needs_lidar
    assert model_info("iid_li").needs_lidar
    if "retinex" in liet.list_models():
        r = model_info("retinex")
        assert not r.learned and r.parameters == 0


def test_recipes_and_presets(tmp_path: Path):
    root = tmp_path / "recipes"
    (root / "configs").mkdir(parents=True)
    (root / "liet.py").write_text('"""Train LIET.\n\nMore."""\n')
    (root / "usi3d.py").write_text("print('no docstring')\n")
    (root / "configs" / "liet_quick.yaml").write_text(
        "# python recipes/liet.py --config recipes/configs/liet_quick.yaml\nsteps: 2\n")
    (root / "configs" / "fast.yaml").write_text(
        "# torchrun --nproc_per_node=2 recipes/usi3d.py --config recipes/configs/fast.yaml\n")
    (root / "configs" / "orphan.yaml").write_text("steps: 1\n")
    recipes = list_recipes(root)
    by_name = {r.path.name: r for r in recipes}
    assert by_name["liet.py"].summary == "Train LIET."
    assert [c.name for c, _ in by_name["liet.py"].presets] == ["liet_quick.yaml"]
    assert by_name["liet.py"].presets[0][1].startswith("python recipes/liet.py")
    assert [c.name for c, _ in by_name["usi3d.py"].presets] == ["fast.yaml"]
    assert [c.name for c, _ in by_name["configs"].presets] == ["orphan.yaml"]
    text = format_listing([model_info("liet")], {"encoder": ["a"]}, recipes, root)
    assert "configs/liet_quick.yaml  $ python recipes/liet.py" in text
    assert list_recipes(tmp_path / "nowhere") == []
