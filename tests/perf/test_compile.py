"""liet.train.compile: optional by config, and a clean fall-back to eager (with a notice)."""

from __future__ import annotations

import torch

import liet
from liet.train import TrainConfig, load_config
from liet.train import compile as C
from liet.train.reuse import GeneratorReuse
from tests.train._helpers import TINY_MODEL


def test_compile_is_a_config_switch_off_by_default(tmp_path):
    assert TrainConfig().compile is False
    f = tmp_path / "c.yaml"
    f.write_text("compile: true\n")
    assert load_config(TrainConfig, f).compile is True


def test_without_a_compiler_training_stays_eager(monkeypatch):
    monkeypatch.setattr(C, "compiler_missing", lambda: "no C++ compiler found")
    model = liet.create_model("usi3d", **TINY_MODEL)
    notices: list[str] = []
    report = C.compile_networks(model, log=notices.append)
    assert report.names == [] and len(notices) == 1 and "no C++ compiler" in notices[0]
    assert not any("forward" in vars(m) for m in model.modules())


class _FakeCompilerError(RuntimeError):
    pass


_FakeCompilerError.__module__ = "torch._inductor.exc"


def test_a_network_that_fails_to_compile_runs_eagerly(monkeypatch):
    calls = []

    def broken_compile(fn, **kw):
        def run(*a, **k):
            calls.append(kw)
            raise _FakeCompilerError("C++ compile error\ndetails")
        return run

    monkeypatch.setattr(C, "compiler_missing", lambda: None)
    monkeypatch.setattr(torch, "compile", broken_compile)
    model = liet.create_model("usi3d", **TINY_MODEL)
    notices: list[str] = []
    report = C.compile_networks(model, log=notices.append)
    assert "I.content_encoder" in report.names and "D_R" in report.names
    x = torch.rand(1, 3, 32, 32) * 2 - 1
    enc = model.domains["I"].content_encoder
    y = enc(x)  # training mode: tries the compiled forward, falls back
    assert calls == [{"dynamic": False}]
    assert len(notices) == 1 and "I.content_encoder failed to compile" in notices[0]
    assert "\n" not in notices[0]
    enc(x)  # no second try, no second notice
    assert len(calls) == 1 and len(notices) == 1
    report.remove()
    assert torch.equal(enc(x), y)


def test_compiled_forward_runs_in_training_mode_only_and_survives_reuse(monkeypatch):
    seen = []

    def fake_compile(fn, **kw):
        def run(*a, **k):
            seen.append(fn)
            return fn(*a, **k)
        return run

    monkeypatch.setattr(C, "compiler_missing", lambda: None)
    monkeypatch.setattr(torch, "compile", fake_compile)
    model = liet.create_model("usi3d", **TINY_MODEL)
    C.compile_networks(model)
    x = torch.rand(1, 3, 32, 32) * 2 - 1
    model.eval()
    model.domains["I"].style_encoder(x)
    assert seen == []  # evaluation and inference: the eager network
    model.train()
    reuse = GeneratorReuse(model)
    with reuse.step():  # the reuse wrapper sits on top of the compiled forward ...
        model.domains["I"].style_encoder(x)
    assert len(seen) == 1
    assert "forward" in vars(model.domains["I"].style_encoder)  # ... and leaves it in place
    model.domains["I"].style_encoder(x)
    assert len(seen) == 2
