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
    """Methods and their presets come from the method registry (liet.train.methods)."""
    from liet.train.methods import get_method, list_methods

    root = tmp_path / "recipes"
    (root / "configs").mkdir(parents=True)
    (root / "liet.py").write_text('"""Train LIET.\n\nMore."""\n')
    (root / "configs" / "liet_quick.yaml").write_text(
        "# python recipes/liet.py --config recipes/configs/liet_quick.yaml\nsteps: 2\n")
    (root / "configs" / "fast.yaml").write_text(
        "# torchrun --nproc_per_node=2 recipes/usi3d.py --config recipes/configs/fast.yaml\n")
    (root / "configs" / "orphan.yaml").write_text("steps: 1\n")
    recipes = list_recipes(root)
    assert [r.method for r in recipes] == [*list_methods(), None]
    by_name = {r.path.name: r for r in recipes}
    assert by_name["liet.py"].summary == get_method("liet").description
    assert [c.name for c, _ in by_name["liet.py"].presets] == ["liet_quick.yaml"]
    assert by_name["liet.py"].presets[0][1].startswith("python recipes/liet.py")
    assert by_name["usi3d.py"].presets == []  # fast.yaml is no registered preset of usi3d
    assert [c.name for c, _ in by_name["configs"].presets] == ["fast.yaml", "orphan.yaml"]
    text = format_listing([model_info("liet")], {"encoder": ["a"]}, recipes, root)
    assert "configs/liet_quick.yaml  $ python recipes/liet.py" in text
    assert "python -m liet.train usi3d" in text  # no recipes/usi3d.py in this folder
    assert list_recipes(tmp_path / "nowhere") == []
    shipped = {r.method: [c.name for c, _ in r.presets] for r in list_recipes()}
    for name in list_methods():
        assert shipped[name] == list(get_method(name).presets.values())
    assert None not in shipped  # every shipped config is some method's preset
