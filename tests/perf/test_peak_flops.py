"""benchmarks/peak_flops.py: the machine's matmul and convolution ceilings, as JSON."""

import importlib
import json

import pytest

PEAK = importlib.import_module("benchmarks.peak_flops")


def test_reports_every_kernel_on_one_thread_every_core_and_side_by_side(tmp_path, monkeypatch):
    import torch

    threads = torch.get_num_threads()
    monkeypatch.setattr(PEAK, "CONV_SHAPES", ((4, 8, 3, 16), (3, 4, 7, 16)))
    monkeypatch.setattr(torch, "get_num_threads", lambda: 2)  # as on a 2-core machine
    out = tmp_path / "peak.json"
    try:
        assert PEAK.main(["--size", "64", "--json", str(out)]) == 0
    finally:
        torch.set_num_threads(threads)
    res = json.loads(out.read_text())
    assert res["dtype"] == "fp32" and res["cores"] == 2
    assert set(res["matmul"]) == {"1 thread", "2 threads", "two 1-thread processes"}
    assert len(res["matmul"]["two 1-thread processes"]) == 2
    assert list(res["conv forward"]) == ["4->8 3x3 @16", "3->4 7x7 @16"]
    figures = [*res["matmul"]["two 1-thread processes"], res["matmul"]["1 thread"],
               *(v for conv in res["conv forward"].values() for v in conv.values())]
    assert all(v > 0 for v in figures)


def test_rates_keep_three_significant_digits():
    """A preempted two-thread team on a loaded core runs at a tiny rate, not at 0."""
    assert PEAK._figure(83.71) == 83.7 and PEAK._figure(156.14) == 156.0
    assert PEAK._figure(0.0123456) == 0.0123 and PEAK._figure(0.0123456) > 0


def test_flop_count_is_two_per_multiply_add(monkeypatch):
    seconds = []
    monkeypatch.setattr(PEAK, "_best_seconds", lambda fn, repeats: seconds.append(1) or 1.0)
    assert PEAK.matmul_gflops(100, "fp32", 1) == pytest.approx(2e6 / 1e9)
    # 3x3, padding 1: the output keeps the 10 x 10 input size
    assert PEAK.conv_gflops(2, 5, 3, 10, "fp32", 1) == pytest.approx(2 * 2 * 5 * 9 * 100 / 1e9)


def test_a_bad_size_is_an_error(capsys):
    with pytest.raises(SystemExit):
        PEAK.main(["--size", "0"])
    assert "--size: expected a positive integer, got 0" in capsys.readouterr().err
