"""benchmarks/profile_iteration.py profiles the quick preset as it trains: its precision
(``auto``) resolved as the recipes resolve it, not a fixed bf16."""

import importlib
import json

import pytest

PROFILE = importlib.import_module("benchmarks.profile_iteration")


@pytest.mark.parametrize("native", [False, True])
def test_auto_follows_the_cpu_and_an_explicit_precision_wins(native, monkeypatch):
    import torch

    monkeypatch.setattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", lambda: native)
    step, _ = PROFILE.quick_step("usi3d", threads=0)
    assert step.trainer.precision == ("bf16" if native else "fp32")
    step, _ = PROFILE.quick_step("usi3d", threads=0, precision="fp32")
    assert step.trainer.precision == "fp32"


def test_one_profiled_iteration_reports_its_precision(tmp_path, monkeypatch, capsys):
    import torch

    monkeypatch.setattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", lambda: False)
    out = tmp_path / "profile.json"
    assert PROFILE.main(["--recipe", "liet", "--iters", "1", "--warmup", "0", "--threads", "0",
                         "--no-data", "--json", str(out)]) == 0
    (res,) = json.loads(out.read_text())
    assert res["precision"] == "fp32" and res["recipe"] == "liet"
    assert "fp32" in capsys.readouterr().out.splitlines()[0]
    shares = dict(res["categories"])
    assert shares["conv forward"] > 0 and shares["conv backward"] > 0
