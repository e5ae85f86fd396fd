"""The USI3D converter reproduces the reference networks' computation (float64, 1e-8)."""

from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

import liet
from liet.cli import main as cli_main
from liet.models import WeightsError, from_usi3d

REFERENCE = Path(__file__).parent / "data" / "usi3d_reference"  # see its README.md


@pytest.fixture(scope="module")
def reference():
    w = {}
    for path in sorted(REFERENCE.glob("weights_*.safetensors")):
        w.update(load_file(str(path)))
    out = load_file(str(REFERENCE / "outputs.safetensors"))

    def part(prefix):
        return {k[len(prefix) + 1:]: v for k, v in w.items() if k.startswith(prefix + ".")}

    gen = {"i": part("gen_i"), "r": part("gen_r"), "s": part("gen_s"), "fs": part("fs"), "fm": part("fm")}
    dis = {"r": part("dis_r"), "s": part("dis_r")}
    return gen, dis, out


def test_decompose_matches_reference(reference):
    gen, dis, out = reference
    model = from_usi3d(gen, dis)
    assert model.config["input_range"] == "unit"
    assert (model.config["dim"], model.config["style_dim"], model.config["mlp_dim"],
            model.config["n_layer"], model.config["dis_dim"]) == (8, 8, 32, 3, 8)
    albedo, shade = model.decompose(out["input"])
    assert albedo.dtype == torch.float64
    torch.testing.assert_close(albedo, (out["albedo"] + 1) / 2, rtol=0, atol=1e-8)
    torch.testing.assert_close(shade, (out["shade"] + 1) / 2, rtol=0, atol=1e-8)


def test_intermediates_match_reference(reference):
    gen, dis, out = reference
    model = from_usi3d(gen, dis)
    with torch.no_grad():
        c, p = model.encode("I", model.to_network(out["input"]))
        torch.testing.assert_close(c, out["content_i"], rtol=0, atol=1e-8)
        torch.testing.assert_close(p, out["style_i"], rtol=0, atol=1e-8)
        codes = model.map_style("I", p)
        torch.testing.assert_close(codes["R"], out["style_ri"], rtol=0, atol=1e-8)
        torch.testing.assert_close(codes["S"], out["style_si"], rtol=0, atol=1e-8)
        torch.testing.assert_close(model.decode("I", c, p), out["recon_i"], rtol=0, atol=1e-8)
        merged = model.merge_style(codes["R"], codes["S"])
        torch.testing.assert_close(merged, out["style_i_merged"], rtol=0, atol=1e-8)
        for i, m in enumerate(model.discriminate("R", out["albedo"])):
            torch.testing.assert_close(m, out[f"dis_r_on_albedo_scale{i}"], rtol=0, atol=1e-8)


def test_paths_and_cli_round_trip(reference, tmp_path):
    gen, dis, out = reference
    torch.save(gen, tmp_path / "gen_00000001.pt")
    torch.save({"r": {"module." + k: v for k, v in dis["r"].items()}, "s": dis["s"]},
               tmp_path / "dis_00000001.pt")
    dst = tmp_path / "usi3d.safetensors"
    assert cli_main(["convert-usi3d", str(tmp_path / "gen_00000001.pt"),
                     str(tmp_path / "dis_00000001.pt"), str(dst)]) == 0
    model = liet.load_model(dst)
    albedo, _ = model.decompose(out["input"])
    torch.testing.assert_close(albedo, (out["albedo"] + 1) / 2, rtol=0, atol=1e-8)


def test_without_discriminator_and_bad_input(reference):
    gen, _, out = reference
    model = from_usi3d(gen)
    albedo, _ = model.decompose(out["input"])
    torch.testing.assert_close(albedo, (out["albedo"] + 1) / 2, rtol=0, atol=1e-8)
    with pytest.raises(WeightsError, match="lacks 'fm'"):
        from_usi3d({k: v for k, v in gen.items() if k != "fm"})
    with pytest.raises(WeightsError, match="disagrees"):
        from_usi3d(gen, dim=64)
    with pytest.raises(FileNotFoundError):
        from_usi3d("/nonexistent/gen.pt")


def _foreign_files(tmp_path):
    (tmp_path / "corrupt.pt").write_bytes(b"\x80\x04 not a torch file")
    torch.save(torch.zeros(3), tmp_path / "tensor.pt")
    torch.save({"i": torch.zeros(3), "r": {}, "s": {}, "fs": {}, "fm": {}}, tmp_path / "flat.pt")
    torch.save({"i": {"weight": torch.zeros(3)}, "r": {}, "s": {}, "fs": {}, "fm": {}},
               tmp_path / "other_layout.pt")
    torch.save({"model": {"weight": torch.zeros(3)}}, tmp_path / "no_parts.pt")
    return {"missing.pt": "not found", "corrupt.pt": "could not be read",
            "tensor.pt": "dict of state dicts", "flat.pt": "'i' is not a state dict",
            "other_layout.pt": "lacks key 'enc_content.model.0.conv.weight'",
            "no_parts.pt": "lacks 'i'"}


def test_cli_rejects_missing_corrupt_and_foreign_files(tmp_path, capsys):
    for name, reason in _foreign_files(tmp_path).items():
        out = tmp_path / "out" / "usi3d.safetensors"
        assert cli_main(["convert-usi3d", str(tmp_path / name), str(out)]) == 1, name
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("liet convert-usi3d: error: "), err
        assert str(tmp_path / name) in err and reason in err, err
        assert not out.exists() and not (tmp_path / "out").exists(), name


def test_cli_error_is_one_line_without_traceback(tmp_path):
    import subprocess
    import sys

    (tmp_path / "gen.pt").write_bytes(b"garbage")
    proc = subprocess.run([sys.executable, "-m", "liet.cli", "convert-usi3d",
                           str(tmp_path / "gen.pt"), str(tmp_path / "out.safetensors")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and proc.stdout == ""
    assert proc.stderr.strip().splitlines() == [
        proc.stderr.strip()] and "Traceback" not in proc.stderr
    assert str(tmp_path / "gen.pt") in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gen.pt"]
