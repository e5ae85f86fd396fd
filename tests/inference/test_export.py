"""``liet export``: ONNX with dynamic batch / height / width, checked against PyTorch."""

from __future__ import annotations

import pytest
import torch

import liet
from liet.cli import main
from liet.inference import ExportError, export_onnx

from .conftest import SMALL

onnx = pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")


def test_cli_export_liet_dynamic_shapes(tmp_path, tiny_liet, capsys):
    out = tmp_path / "liet.onnx"
    rc = main(["export", "--checkpoint", str(tiny_liet), "--onnx", str(out), "--size", "32x40"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "max abs diff" in text
    model = onnx.load(str(out))
    onnx.checker.check_model(model)
    assert [i.name for i in model.graph.input] == ["image"]
    assert [o.name for o in model.graph.output] == ["albedo", "shade"]
    assert model.opset_import[0].version == 17

    # other batch sizes and sizes that are not multiples of 4 (the graph pads itself)
    ref = liet.load_model(tiny_liet)
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    for shape in ((3, 3, 29, 45), (1, 3, 48, 36)):
        x = torch.rand(*shape)
        albedo, shade = session.run(None, {"image": x.numpy()})
        ra, rs = ref.decompose(x)
        assert albedo.shape == shape and shade.shape == shape
        assert float((torch.from_numpy(albedo) - ra).abs().max()) < 1e-4
        assert float((torch.from_numpy(shade) - rs).abs().max()) < 1e-4


def test_export_usi3d_api(tmp_path):
    model = liet.create_model("usi3d", **SMALL).double()  # exported as a float32 copy
    report = export_onnx(model, tmp_path / "u.onnx", example_size=(32, 32), opset=17)
    assert report.max_abs_diff is not None and report.max_abs_diff < 1e-3
    assert next(model.parameters()).dtype == torch.float64  # the model is left alone
    assert report.checked_sizes == ((2, 32, 32), (1, 35, 33))


def test_export_refuses_lidar_models(tmp_path, tiny_iid_li, capsys):
    rc = main(["export", "--checkpoint", str(tiny_iid_li), "--onnx", str(tmp_path / "x.onnx")])
    assert rc == 1
    assert "needs LiDAR" in capsys.readouterr().err
    assert not (tmp_path / "x.onnx").exists()
    if "retinex" in liet.list_models():
        with pytest.raises(ExportError, match="no learned parameters"):
            export_onnx(liet.create_model("retinex"), tmp_path / "r.onnx")


def test_export_bad_size(tmp_path, tiny_liet):
    with pytest.raises(SystemExit):
        main(["export", "--checkpoint", str(tiny_liet), "--onnx", str(tmp_path / "x.onnx"),
              "--size", "32"])
