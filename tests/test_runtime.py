"""liet.runtime: the one device choice and the one autocast of every entry point."""

import pytest
import torch

from liet.runtime import DeviceError, autocast, resolve_device


def test_resolve_device_cpu_and_auto():
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device(torch.device("cpu")) == torch.device("cpu")
    expected = "cuda" if torch.cuda.is_available() else "cpu"
    assert resolve_device("auto").type == expected
    assert resolve_device(None).type == expected


@pytest.mark.parametrize("spec", ["gpu", "cuda:x", "tpu"])
def test_resolve_device_rejects_malformed(spec):
    with pytest.raises(DeviceError, match=spec.split(":")[0]):
        resolve_device(spec)


def test_resolve_device_cuda_without_gpu_names_the_fix(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(DeviceError, match="CUDA is not available"):
        resolve_device("cuda")
    assert issubclass(DeviceError, ValueError)


def test_autocast_precisions():
    x, w = torch.rand(2, 4), torch.rand(3, 4)
    with autocast("cpu", "bf16"):
        assert torch.nn.functional.linear(x, w).dtype == torch.bfloat16
    with autocast(torch.device("cpu"), "fp32"):
        assert torch.nn.functional.linear(x, w).dtype == torch.float32
    with pytest.raises(ValueError, match="fp16"):
        autocast("cpu", "fp16")


@pytest.fixture
def cpu_bf16(monkeypatch):
    """Set whether the CPU counts as computing bf16 natively; the notice unsent."""
    import liet.runtime as runtime

    monkeypatch.setattr(runtime, "_warned_emulated", set())

    def set_native(native: bool) -> None:
        monkeypatch.setattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", lambda: native)
    return set_native


@pytest.mark.parametrize("native, expected", [(True, "bf16"), (False, "fp32")])
def test_auto_precision_is_bf16_only_where_the_cpu_computes_it(cpu_bf16, native, expected):
    from liet.runtime import native_bf16, resolve_precision

    cpu_bf16(native)
    assert native_bf16("cpu") is native
    assert resolve_precision("auto", "cpu") == expected
    with autocast("cpu", "auto"):
        y = torch.nn.functional.linear(torch.rand(2, 4), torch.rand(3, 4))
    assert y.dtype == {"bf16": torch.bfloat16, "fp32": torch.float32}[expected]
    assert resolve_precision("fp32", "cpu") == "fp32"


def test_bf16_asked_for_on_an_emulating_cpu_runs_with_one_notice(cpu_bf16, capsys):
    from liet.runtime import resolve_precision

    cpu_bf16(True)
    assert resolve_precision("bf16", "cpu") == "bf16"
    assert capsys.readouterr().err == ""
    cpu_bf16(False)
    assert [resolve_precision("bf16", "cpu") for _ in range(3)] == ["bf16"] * 3
    err = capsys.readouterr().err
    assert err.count("notice") == 1 and "precision=auto picks fp32" in err


def test_native_bf16_is_false_where_the_build_cannot_tell(monkeypatch):
    from liet.runtime import native_bf16

    def missing():
        raise RuntimeError("no oneDNN")
    monkeypatch.setattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", missing)
    assert native_bf16("cpu") is False
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert native_bf16("cuda") is False
