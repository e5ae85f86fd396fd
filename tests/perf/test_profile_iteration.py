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


def test_one_profiled_iteration_reports_its_precision_and_convolutions(tmp_path, monkeypatch,
                                                                       capsys):
    import torch

    monkeypatch.setattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", lambda: False)
    out = tmp_path / "profile.json"
    assert PROFILE.main(["--recipe", "liet", "--iters", "1", "--warmup", "0", "--threads", "0",
                         "--no-data", "--shapes", "--json", str(out)]) == 0
    (res,) = json.loads(out.read_text())
    assert res["precision"] == "fp32" and res["recipe"] == "liet"
    text = capsys.readouterr().out
    assert "fp32" in text.splitlines()[0] and "| convolution (input, weight) |" in text
    shares = dict(res["categories"])
    assert shares["conv forward"] > 0 and shares["conv backward"] > 0
    rows = {(tuple(r["input"]), tuple(r["weight"])): r for r in res["conv_shapes"]}
    res_block = rows[(1, 64, 34, 34), (64, 64, 3, 3)]  # dim 16 after two down-samplings
    assert res_block["calls"] > 0 and res_block["forward_gflops"] > 0
    assert res_block["backward_gflops"] > 0
    times = [r["forward_s"] + r["backward_s"] for r in res["conv_shapes"]]
    assert times == sorted(times, reverse=True)


@pytest.mark.parametrize("dtype", ["float32", "bfloat16"])  # bf16: the slow kernels where emulated
@pytest.mark.parametrize("input_grad", [False, True])
def test_backward_counts_the_gradients_it_computes(input_grad, dtype):
    import torch
    from torch.profiler import ProfilerActivity, profile

    conv = torch.nn.Conv2d(3, 4, 3).to(getattr(torch, dtype))
    x = torch.randn(2, 3, 10, 10, dtype=conv.weight.dtype, requires_grad=input_grad)
    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        conv(x).sum().backward()
    (row,) = PROFILE.conv_shapes(prof.events(), 1)
    assert row["input"] == [2, 3, 10, 10] and row["weight"] == [4, 3, 3, 3] and row["calls"] == 1
    forward = 2 * (2 * 4 * 8 * 8) * 3 * 3 * 3 / 1e9  # 2 x multiply-adds of the output
    assert row["forward_gflops"] * row["forward_s"] == pytest.approx(forward)
    grads = 2 if input_grad else 1  # the weight's gradient always, the input's if it needs one
    assert row["backward_gflops"] * row["backward_s"] == pytest.approx(grads * forward)
