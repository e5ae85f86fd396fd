"""benchmarks/bench.py reads the methods from the one method registry (no list of its own)."""

import importlib

import pytest

from liet.train.methods import METHODS, Method, get_method, list_methods, register_method

BENCH = importlib.import_module("benchmarks.bench")


def test_the_quick_sweep_has_every_method_with_its_preset_settings(monkeypatch):
    import torch

    for native, dtype in ((True, "bf16"), (False, "fp32")):  # precision: auto, resolved
        monkeypatch.setattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", lambda n=native: n)
        assert {c["dtype"] for c in BENCH.quick_preset_configs()} == {dtype}
    configs = BENCH.quick_preset_configs()
    assert [c["recipe"] for c in configs] == list_methods()
    for c in configs:
        assert c["crop"] == 128 and c["channels_last"]
        assert c["threads"] == 1 and c["preset_loss"]


def test_the_paper_sweep_has_every_method_and_the_reference_sizes():
    rows = BENCH.paper_sweep()
    assert {r for r, *_ in rows} == set(list_methods())
    assert ("usi3d", 256, "fp32", False) in rows  # the reference's published timings
    for method in list_methods():
        assert (method, 128, "fp32", False) in rows and (method, 256, "bf16", True) in rows


@pytest.fixture
def another_method():
    base = get_method("usi3d")  # its model, objective and presets under a new name
    yield register_method(Method(name="_another", model=base.model, loss=base.loss,
                                 objective=base.objective, description="usi3d again",
                                 presets=dict(base.presets)))
    METHODS._builders.pop("_another")


def test_a_new_method_joins_both_sweeps(another_method):
    assert "_another" in [c["recipe"] for c in BENCH.quick_preset_configs()]
    assert ("_another", 128, "bf16", True) in BENCH.paper_sweep()


def test_after_preload_reaches_this_checkouts_workers_only(tmp_path, monkeypatch):
    """``--after-preload LIB``: the after tree's workers run with LIB preloaded (as make demo
    and make reproduce run), the before tree's keep the environment's allocator."""
    import argparse

    monkeypatch.delenv("LD_PRELOAD", raising=False)
    lib = tmp_path / "libcaching_malloc.so"
    lib.write_bytes(b"")
    a = argparse.Namespace(omp_wait_policy="auto", threads=1, after_preload=str(lib))
    assert BENCH._worker_env(a, None)["LD_PRELOAD"] == str(lib)
    assert BENCH._worker_env(a, str(BENCH.REPO))["LD_PRELOAD"] == str(lib)
    assert "LD_PRELOAD" not in BENCH._worker_env(a, str(tmp_path))  # another tree: the before side
    a.after_preload = None
    assert "LD_PRELOAD" not in BENCH._worker_env(a, None)
    a.after_preload = str(tmp_path / "missing.so")
    with pytest.raises(SystemExit, match="missing.so"):
        BENCH._worker_env(a, None)
