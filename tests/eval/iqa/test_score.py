"""liet.eval.iqa.score, pluggable backends (no downloads) and ``liet iqa``."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import torch

from liet.cli import main
from liet.eval.iqa import (
    IQABackendError,
    available_metrics,
    iqa_backend,
    piqe,
    register_backend,
    score,
)
from liet.inference import write_image


def test_score_batch_list_and_paths(tmp_path):
    batch = torch.rand(3, 3, 32, 32, generator=torch.Generator().manual_seed(0))
    per = score(batch, reduction="none")["piqe"]
    assert len(per) == 3 and per == [piqe(x) for x in batch]
    assert score(batch)["piqe"] == pytest.approx(np.mean(per))
    assert score(list(batch))["piqe"] == pytest.approx(np.mean(per))
    write_image(tmp_path / "a.png", batch[0])
    assert score(tmp_path / "a.png")["piqe"] == pytest.approx(piqe(batch[0]), abs=1.0)
    assert np.isnan(score([])["piqe"])
    with pytest.raises(ValueError, match="reduction"):
        score(batch, reduction="sum")


def test_learned_metrics_need_local_weights():
    assert "piqe" in available_metrics()
    for name in ("maniqa", "musiq", "brisque", "niqe"):
        with pytest.raises(IQABackendError, match="does not ship or download"):
            score(torch.rand(3, 16, 16), metrics=(name,))
    with pytest.raises(IQABackendError, match="unknown IQA metric"):
        iqa_backend("no_such_metric")
    with pytest.raises(IQABackendError, match="not found"):
        iqa_backend("maniqa", weights="/nonexistent/maniqa.pt")


def test_register_backend_and_torchscript_weights(tmp_path):
    register_backend("test_mean", lambda x: float(x.mean()), higher_is_better=True,
                     overwrite=True)
    assert score(torch.full((3, 8, 8), 0.5), metrics=("piqe", "test_mean"))["test_mean"] == 0.5
    with pytest.raises(ValueError, match="already registered"):
        register_backend("piqe", lambda x: 0.0, higher_is_better=False)

    class Scorer(torch.nn.Module):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return x.mean(dim=(1, 2, 3))

    # a torch.export archive with dynamic H, W
    h, w = torch.export.Dim("h", min=2), torch.export.Dim("w", min=2)
    prog = torch.export.export(Scorer(), (torch.rand(1, 3, 8, 8),),
                               dynamic_shapes={"x": {2: h, 3: w}})
    torch.export.save(prog, str(tmp_path / "scorer.pt2"))
    backend = iqa_backend("test_export", weights=tmp_path / "scorer.pt2")
    assert backend.higher_is_better
    assert score(torch.full((3, 8, 12), 0.25), metrics=("test_export",)) == {"test_export": 0.25}
    # a TorchScript file
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # TorchScript is deprecated in torch
        torch.jit.save(torch.jit.script(Scorer()), str(tmp_path / "scorer.pt"))
    iqa_backend("test_script", weights=tmp_path / "scorer.pt", higher_is_better=False)
    assert score(torch.full((3, 8, 8), 0.5), metrics=("test_script",)) == {"test_script": 0.5}
    (tmp_path / "junk.pt").write_bytes(b"junk")
    with pytest.raises(IQABackendError, match="not a TorchScript module or torch.export archive"):
        iqa_backend("test_junk", weights=tmp_path / "junk.pt")


def test_cli_iqa(tmp_path, capsys):
    g = torch.Generator().manual_seed(0)
    for name in ("a", "b"):
        write_image(tmp_path / f"{name}_albedo.png", torch.rand(3, 32, 32, generator=g))
    write_image(tmp_path / "a_shade.png", torch.full((3, 32, 32), 0.5))
    out_json = tmp_path / "iqa.json"
    assert main(["iqa", str(tmp_path), "--per-image", "--json", str(out_json)]) == 0
    out = capsys.readouterr().out
    assert "a_albedo.png" in out and "a_shade.png" not in out
    assert "piqe:" in out and "mean of 2 image(s)" in out
    data = json.loads(out_json.read_text())
    assert set(data["images"]) == {"a_albedo.png", "b_albedo.png"}
    assert main(["iqa", str(tmp_path), "--pattern", "*_shade.png"]) == 0
    assert "piqe: 100.00" in capsys.readouterr().out  # a flat image
    assert main(["iqa", str(tmp_path), "--metrics", "maniqa"]) == 2
    assert "weights" in capsys.readouterr().err
    assert main(["iqa", str(tmp_path / "none")]) == 2
