"""The README's snippets and commands, run as written on small data.

Every ```python block and every ``liet ...`` command of README.md is either run here or
named in NOT_RUN with the reason. A command runs after a fixed set of substitutions that
only make it small or point it at the test's data (``--n-train 2000`` -> ``2``, the KITTI
folder -> a hand-made frame, ``runs/<run>/...`` -> a tiny checkpoint); a substitution
that no longer matches the README fails the test, so the README cannot drift from what
runs.
"""

from __future__ import annotations

import contextlib
import glob
import io
import re
import shlex
from pathlib import Path

import numpy as np
import pytest
import torch

import liet
from liet.cli import main
from liet.data.io import write_image
from liet.data.synthetic.generate import default_dataset_root

README = Path(__file__).resolve().parents[1] / "README.md"
TINY = dict(dim=8, style_dim=4, mlp_dim=16, n_layer=3)

# liet commands that need what a test cannot have, with the reason
NOT_RUN = {
    "liet convert-usi3d": "needs released USI3D .pt checkpoints (tests/models/test_convert_usi3d.py)",
}


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README.read_text(), flags=re.S)


def _commands() -> list[str]:
    """Every `liet ...` command of the README's bash blocks (continuations joined)."""
    out = []
    for block in _blocks("bash"):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split("  #")[0].strip()
            if line.startswith("liet "):
                out.append(" ".join(line.split()))
    return out


def _sub(cmd: str, subs: list[tuple[str, str]]) -> str:
    for old, new in subs:
        assert old in cmd, f"README command changed: {old!r} not in {cmd!r}"
        cmd = cmd.replace(old, new)
    return cmd


def _run(cmd: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(shlex.split(cmd)[1:])
    return rc, out.getvalue(), err.getvalue()


def _kitti(root: Path) -> Path:
    """One 12 x 16 KITTI-layout frame whose Velodyne frame is the camera frame."""
    for sub in ("image_2", "velodyne", "calib"):
        (root / sub).mkdir(parents=True)
    write_image(root / "image_2" / "000000.png", np.full((12, 16, 3), 0.5))
    fmt = lambda m: " ".join(f"{v:.6e}" for v in np.ravel(m))  # noqa: E731
    p2 = np.array([[10.0, 0, 8, 0], [0, 10, 6, 0], [0, 0, 1, 0]])
    (root / "calib" / "000000.txt").write_text(
        f"P2: {fmt(p2)}\nR0_rect: {fmt(np.eye(3))}\nTr_velo_to_cam: {fmt(np.eye(3, 4))}\n")
    np.array([[0, 0, 10, 0.3], [0.25, -0.25, 5, 0.9]], np.float32).tofile(
        root / "velodyne" / "000000.bin")
    return root


@pytest.fixture(autouse=True)
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def test_every_readme_command_is_covered():
    handled = ("liet synth", "liet prepare-kitti", "liet check-data", "liet eval",
               "liet decompose", "liet export", "liet iqa", "liet ls", *NOT_RUN)
    for cmd in _commands():
        assert cmd.startswith(handled), f"README command not exercised by this test: {cmd}"


def test_python_snippets_models_and_losses(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocks = _blocks("python")
    assert len(blocks) == 3, "README python blocks changed: update this test"
    models, losses = blocks[0], blocks[1]
    assert "liet.create_model(\"liet\"" in models and "AlbedoAlignmentLoss" in losses
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(models, "README.md (models)", "exec"), {})
        exec(compile(losses, "README.md (losses)", "exec"), {})
    assert "'liet'" in out.getvalue() and (tmp_path / "liet.safetensors").is_file()


def test_commands_and_evaluation_snippet(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cmds = {c.split()[1]: [] for c in _commands()}
    for c in _commands():
        cmds[c.split()[1]].append(c)

    # data: a small synthetic set, a hand-made KITTI frame, their checks
    (synth,) = cmds["synth"]
    rc, out, err = _run(_sub(synth, [("--n-train 2000", "--n-train 2"),
                                     ("--n-test 100", "--n-test 4 --n-domain 2"),
                                     ("--size 240x320", "--size 96x128")]))
    assert rc == 0, err
    assert (tmp_path / "data" / "synth" / "judgments" / "all.csv").is_file()
    (kitti,) = cmds["prepare-kitti"]
    rc, out, err = _run(_sub(kitti, [("/data/kitti/training", str(_kitti(tmp_path / "k")))]))
    assert rc == 0 and "wrote 1 frame(s)" in out, err
    (check,) = cmds["check-data"]
    rc, out, err = _run(check)
    assert rc == 0 and out.startswith("no problems in ") and "1 items" in out, err

    # the evaluation snippet, inside the dataset folder: the ground truth scores WHDR 0
    snippet = _blocks("python")[2]
    assert "load_judgments(\"judgments/all.csv\")" in snippet
    monkeypatch.chdir(tmp_path / "data" / "synth")
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(snippet, "README.md (evaluation)", "exec"), {})
    assert out.getvalue() == "0.0\n"
    monkeypatch.chdir(tmp_path)

    # tiny trained-model stand-ins where the README's commands expect training runs
    for run in ("liet-20250101-120000", "liet-20250102-090000"):
        ckpt = tmp_path / "runs" / run / "checkpoints" / "model.safetensors"
        ckpt.parent.mkdir(parents=True)
        liet.save_model(liet.create_model("liet", **TINY), ckpt)

    (ev,) = cmds["eval"]
    pattern = "runs/liet-*/checkpoints/model.safetensors"
    expanded = " ".join(sorted(glob.glob(pattern)))  # as the shell expands it
    for var in ("LIET_SYNTHETIC_DIR", "LIET_DATA_DIR"):
        monkeypatch.delenv(var, raising=False)
    cache = f"~/.cache/liet/{default_dataset_root().name}"  # where the recipes put it
    assert cache in ev and README.read_text().count(cache) >= 2  # eval, cd
    rc, out, err = _run(_sub(ev, [(pattern, expanded), (cache, "data/synth")]))
    assert rc == 0, err
    table = out.splitlines()
    assert table[0].split()[:3] == ["model", "balanced/f_score", "balanced/whdr"]
    assert [r.split()[0] for r in table[2:]] == ["retinex", "baseline_s", "liet", "liet"]
    assert "liet (liet-20250101-120000)" in out and "liet (liet-20250102-090000)" in out
    assert (tmp_path / "results.json").is_file()

    # using models on photos
    assert "RUN=$(ls -d runs/liet-* | tail -1)" in README.read_text()
    run = ("$RUN", sorted(glob.glob("runs/liet-*"))[-1])  # what that line sets
    for i, size in enumerate(((40, 52), (30, 30))):
        write_image(tmp_path / "photos" / f"p{i}.png", np.random.default_rng(i).random((*size, 3)))
    for cmd in cmds["decompose"]:
        rc, out, err = _run(_sub(cmd, [run] if "$RUN" in cmd else []))
        assert rc == 0 and "decomposed 2 of 2" in out, err
    assert (tmp_path / "out" / "p0_side.png").is_file()
    (export,) = cmds["export"]
    rc, out, err = _run(_sub(export, [run, ("liet.onnx", "liet.onnx --size 32x32")]))
    assert rc == 0 and (tmp_path / "liet.onnx").is_file(), err
    (iqa,) = cmds["iqa"]
    rc, out, err = _run(iqa)
    assert rc == 0 and out.startswith("piqe: "), err
    (ls,) = cmds["ls"]
    rc, out, err = _run(ls)
    assert rc == 0 and "retinex" in out and "munit_content" in out, err
