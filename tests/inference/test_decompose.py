"""``liet decompose`` end to end, and the decompose_files API."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

import liet
from liet.cli import main
from liet.inference import decompose_files, write_image

from .conftest import SMALL

REPO = Path(__file__).resolve().parents[2]


def _shape(path) -> tuple[int, ...]:
    arr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert arr is not None, f"{path} was not written"
    assert arr.dtype == np.uint8
    return arr.shape


def test_cli_folder_with_corrupt_file(photos, tmp_path, model_args, capsys):
    out = tmp_path / "out"
    rc = main(["decompose", str(photos), *model_args, "--out", str(out), "--batch-size", "2"])
    err = capsys.readouterr().err
    assert rc == 1
    assert "broken.png" in err and "not a readable image" in err
    assert "1 failed" in err
    # the readable files were all written, at their own size, as 8-bit RGB
    assert _shape(out / "odd_albedo.png") == (37, 50, 3)
    assert _shape(out / "odd_shade.png") == (37, 50, 3)
    assert _shape(out / "rgba_albedo.png") == (40, 44, 3)
    assert _shape(out / "gray16_shade.png") == (36, 36, 3)
    assert not (out / "broken_albedo.png").exists() and not (out / "notes_albedo.png").exists()
    assert not (out / "odd_side.png").exists()


def test_cli_max_side_and_side_by_side(photos, tmp_path, model_args, capsys):
    out = tmp_path / "out"
    rc = main(["decompose", str(photos / "odd.png"), str(photos / "rgba.png"), *model_args,
               "--out", str(out), "--max-side", "20", "--side-by-side"])
    assert rc == 0, capsys.readouterr().err
    assert "decomposed 2 of 2" in capsys.readouterr().out
    assert _shape(out / "odd_albedo.png") == (15, 20, 3)  # 37x50 -> longer side 20
    assert _shape(out / "rgba_shade.png") == (18, 20, 3)  # 40x44 -> 18x20
    assert _shape(out / "odd_side.png") == (15, 60, 3)  # input | albedo | shade
    side = cv2.imread(str(out / "odd_side.png"))[:, :, ::-1]
    albedo = cv2.imread(str(out / "odd_albedo.png"))[:, :, ::-1]
    assert np.array_equal(side[:, 20:40], albedo)


def test_cli_learned_checkpoint_bf16_batches(tmp_path, tiny_liet, capsys):
    inputs, out = tmp_path / "in", tmp_path / "out"
    for name in ("a", "b", "c"):  # one batch of two, then one of one
        write_image(inputs / f"{name}.png", torch.rand(3, 24, 28))
    rc = main(["decompose", str(inputs), "--checkpoint", str(tiny_liet), "--out", str(out),
               "--batch-size", "2", "--precision", "bf16", "--device", "cpu"])
    assert rc == 0, capsys.readouterr().err
    for name in ("a", "b", "c"):
        assert _shape(out / f"{name}_albedo.png") == (24, 28, 3)


def test_cli_random_weights_warning(photos, tmp_path, capsys, monkeypatch):
    build = liet.create_model  # keep the test fast: a tiny "default" liet
    monkeypatch.setattr(liet, "create_model", lambda name, **kw: build(name, **SMALL))
    rc = main(["decompose", str(photos / "odd.png"), "--model", "liet", "--out",
               str(tmp_path / "o"), "--max-side", "32"])
    assert rc == 0
    assert "RANDOM weights" in capsys.readouterr().err


def test_cli_iid_li_needs_lidar(photos, tmp_path, tiny_iid_li, capsys):
    rc = main(["decompose", str(photos / "odd.png"), "--checkpoint", str(tiny_iid_li),
               "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2
    assert "needs LiDAR" in err and "--lidar DIR" in err
    assert not (tmp_path / "o" / "odd_albedo.png").exists()


def test_cli_iid_li_with_lidar(photos, tmp_path, tiny_iid_li, capsys):
    lidar_dir = tmp_path / "scan" / "lidar"
    lidar_dir.mkdir(parents=True)
    rng = np.random.default_rng(0)
    lidar = (rng.random((37, 50)) * 65535).astype(np.uint16)
    lidar[rng.random((37, 50)) < 0.6] = 0  # sparse returns
    cv2.imwrite(str(lidar_dir / "odd.png"), lidar)
    out = tmp_path / "out"
    rc = main(["decompose", str(photos / "odd.png"), str(photos / "rgba.png"), "--checkpoint",
               str(tiny_iid_li), "--lidar", str(lidar_dir), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1  # rgba has no LiDAR map
    assert "no LiDAR intensity for 'rgba'" in err
    assert _shape(out / "odd_albedo.png") == (37, 50, 3)


def test_cli_usage_errors(photos, tmp_path, capsys):
    with pytest.raises(SystemExit):  # --model or --checkpoint is required
        main(["decompose", str(photos), "--out", str(tmp_path)])
    rc = main(["decompose", str(photos), "--model", "no_such_model", "--out", str(tmp_path)])
    assert rc == 2 and "no_such_model" in capsys.readouterr().err
    rc = main(["decompose", str(photos), "--checkpoint", str(tmp_path / "nope.safetensors"),
               "--out", str(tmp_path)])
    assert rc == 2 and "nope.safetensors" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    rc = main(["decompose", str(empty), "--model", "liet", "--out", str(tmp_path / "o")])
    assert rc == 1 and "no input images" in capsys.readouterr().err


def test_api_results_in_input_order(photos, tmp_path):
    write_image(photos / "dup.png", torch.rand(3, 24, 24))
    (photos / "other").mkdir()
    write_image(photos / "other" / "dup.png", torch.rand(3, 24, 24))
    seen = []
    results = decompose_files(
        liet.create_model("liet", **SMALL),
        [photos / "odd.png", photos / "broken.png", photos / "dup.png",
         photos / "other" / "dup.png"],
        tmp_path / "out", batch_size=3, on_result=seen.append,
    )
    assert [r.path.name for r in results] == ["odd.png", "broken.png", "dup.png", "dup.png"]
    assert [r.ok for r in results] == [True, False, True, False]
    assert "would overwrite" in results[3].error
    assert results[0].size == (37, 50) and set(results[0].outputs) == {"albedo", "shade"}
    assert len(seen) == 4


def test_api_model_failure_is_per_file(tmp_path):
    """An image too small for the network fails alone; the batch-mate is retried and kept."""
    model = liet.create_model("liet", **SMALL)
    write_image(tmp_path / "tiny.png", torch.rand(3, 5, 5))
    write_image(tmp_path / "fine.png", torch.rand(3, 32, 32))
    results = decompose_files(model, [tmp_path], tmp_path / "out", batch_size=2)
    by_name = {r.path.name: r for r in results}
    assert by_name["fine.png"].ok
    assert not by_name["tiny.png"].ok and "tiny.png" in by_name["tiny.png"].error
    assert "5x5" in by_name["tiny.png"].error


def test_api_bad_options(tmp_path):
    model = liet.create_model("liet", **SMALL)
    with pytest.raises(ValueError, match="precision"):
        decompose_files(model, [], tmp_path, precision="fp16")
    with pytest.raises(ValueError, match="batch_size"):
        decompose_files(model, [], tmp_path, batch_size=0)
    iid = liet.create_model("iid_li", **SMALL)
    with pytest.raises(ValueError, match="needs LiDAR"):
        decompose_files(iid, [], tmp_path)


# ----------------------------------------------------------------------------- error paths
def _files(folder) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")) if folder.exists() else []


def test_cli_out_is_an_existing_file(photos, tmp_path, model_args, capsys):
    target = tmp_path / "out.png"
    target.write_bytes(b"keep me")
    rc = main(["decompose", str(photos / "odd.png"), *model_args, "--out", str(target)])
    err = capsys.readouterr().err
    assert rc == 2 and err == f"error: --out {target} is an existing file, not a folder\n"
    assert target.read_bytes() == b"keep me" and _files(tmp_path) == ["out.png", "photos"] + [
        f"photos/{p.name}" for p in sorted(photos.iterdir())]


@pytest.mark.parametrize("where", ["below_a_file", "proc"])
def test_cli_out_in_an_unwritable_place(photos, tmp_path, model_args, capsys, where):
    (tmp_path / "file.txt").write_text("x")
    out = tmp_path / "file.txt" / "out" if where == "below_a_file" else "/proc/liet-test/out"
    before = _files(tmp_path)
    rc = main(["decompose", str(photos / "odd.png"), *model_args, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err
    assert err.startswith(f"error: --out {out}: cannot write there (")
    assert _files(tmp_path) == before and not os.path.exists("/proc/liet-test")


def test_cli_every_input_failing_leaves_no_out_folder(photos, tmp_path, model_args, capsys):
    out = tmp_path / "new" / "out"
    rc = main(["decompose", str(photos / "broken.png"), str(photos / "missing.png"),
               *model_args, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1 and "broken.png" in err and "missing.png" in err
    assert "2 failed; nothing was written to" in err and "Traceback" not in err
    assert not (tmp_path / "new").exists()


def test_cli_ctrl_c_keeps_finished_images(photos, tmp_path, model_args, capsys, monkeypatch):
    import liet.inference.decompose as dec

    real, calls = dec._run_batch, []

    def interrupted_second_time(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(dec, "_run_batch", interrupted_second_time)
    out = tmp_path / "out"
    rc = main(["decompose", str(photos / "odd.png"), str(photos / "rgba.png"), *model_args,
               "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 130 and "Traceback" not in err
    assert err == (f"liet decompose: interrupted; 1 image(s) finished before, their outputs are "
                   f"in {out}\n")
    assert _files(out) == ["odd_albedo.png", "odd_shade.png"]  # no partial file of rgba


def test_cli_progress_and_skipped_entries(photos, tmp_path, model_args, capsys):
    cv2.imwrite(str(photos / "scan.bmp"), _smooth_rgb_bgr(20, 24))
    (photos / "sub").mkdir()
    out = tmp_path / "out"
    rc = main(["decompose", str(photos), *model_args, "--out", str(out), "--progress"])
    err = capsys.readouterr().err
    assert rc == 1  # broken.png
    assert "decompose" in err and "5/5" in err  # the tqdm bar, on stderr
    assert "skipped 2 folder entries:" in err
    assert f"  {photos / 'notes.txt'}: not an image file (.txt)" in err
    assert f"  {photos / 'sub'}: a folder (folders are not searched recursively)" in err
    assert _shape(out / "scan_albedo.png") == (20, 24, 3)  # .bmp read like the loaders do


def _smooth_rgb_bgr(h, w):
    from .conftest import _smooth_rgb

    return _smooth_rgb(h, w, 5)[:, :, ::-1]


def test_cli_threads_option(photos, tmp_path, model_args):
    n = torch.get_num_threads()
    assert main(["decompose", str(photos / "odd.png"), *model_args, "--out", str(tmp_path / "o"),
                 "--threads", "2"]) == 0
    assert torch.get_num_threads() == n  # restored after the command
    with pytest.raises(SystemExit):
        main(["decompose", str(photos / "odd.png"), *model_args, "--out", str(tmp_path),
              "--threads", "-1"])


PLUGIN = '''
"""A user's module registering a custom encoder (the plugin of the CLI test)."""
from liet.models import ENCODERS
from liet.models.encoders import ContentEncoder, MunitContentOptions


@ENCODERS.register(options=MunitContentOptions)
def plugin_test_encoder(in_ch, opts):
    # the MUNIT content encoder with one residual block
    return ContentEncoder(in_ch, opts.dim, opts.n_downsample, 1, opts.activ, opts.pad_type)
'''


@pytest.fixture
def restore_registry():
    """Undo the registrations and imports a plugin makes in this process."""
    from liet.models import ENCODERS

    builders, options, modules = dict(ENCODERS._builders), dict(ENCODERS._options), set(sys.modules)
    yield
    ENCODERS._builders.clear()
    ENCODERS._builders.update(builders)
    ENCODERS._options.clear()
    ENCODERS._options.update(options)
    for name in set(sys.modules) - modules:
        del sys.modules[name]


def test_cli_plugin_registers_a_custom_part(tmp_path, photos, capsys, monkeypatch,
                                            restore_registry):
    """A checkpoint built with a part of the user's own code opens once --plugin imports it."""
    from liet.models import ENCODERS

    plugin = tmp_path / "my_parts.py"
    plugin.write_text(PLUGIN)
    ckpt = tmp_path / "custom.safetensors"
    monkeypatch.syspath_prepend(str(tmp_path))
    import my_parts  # noqa: F401  (registers plugin_test_encoder)

    model = liet.create_model("liet", content_encoder="plugin_test_encoder", **SMALL)
    liet.save_model(model, ckpt)
    del ENCODERS._builders["plugin_test_encoder"], ENCODERS._options["plugin_test_encoder"]
    del sys.modules["my_parts"]  # as in a fresh session
    base = ["decompose", str(photos / "odd.png"), "--checkpoint", str(ckpt), "--device", "cpu"]

    assert main([*base, "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "unknown encoder 'plugin_test_encoder'" in err and "--plugin MODULE" in err
    assert not (tmp_path / "a").exists()
    assert main([*base, "--out", str(tmp_path / "d"), "--plugin", "no_such_mod"]) == 2
    assert capsys.readouterr().err == ("liet decompose: --plugin no_such_mod: no module named "
                                       "'no_such_mod' (give an importable module name or the "
                                       "path of a .py file)\n")

    # by module name, found in the current folder (as `python -m` finds it)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p != str(tmp_path)])
    assert main(["--plugin", "my_parts", *base, "--out", str(tmp_path / "c")]) == 0
    assert _shape(tmp_path / "c" / "odd_albedo.png") == (37, 50, 3)

    # end to end in a fresh interpreter, by file path
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    r = subprocess.run([sys.executable, "-m", "liet.cli", *base, "--out", str(tmp_path / "b"),
                        "--plugin", str(plugin)], env=env, cwd=REPO, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    assert _shape(tmp_path / "b" / "odd_albedo.png") == (37, 50, 3)


def test_plugin_entry_points_are_loaded(monkeypatch, tmp_path):
    """Installed plugins: every entry point of the liet.plugins group is imported."""
    import importlib.metadata

    import liet.cli as cli

    (tmp_path / "ep_plugin_mod.py").write_text("LOADED = True\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    ep = importlib.metadata.EntryPoint("mine", "ep_plugin_mod", cli.PLUGIN_GROUP)
    broken = importlib.metadata.EntryPoint("broken", "ep_missing_mod", cli.PLUGIN_GROUP)
    groups = {cli.PLUGIN_GROUP: [ep]}
    monkeypatch.setattr(importlib.metadata, "entry_points",
                        lambda group: groups.get(group, []))
    assert cli.load_plugins() == ["ep_plugin_mod"]
    assert sys.modules["ep_plugin_mod"].LOADED
    groups[cli.PLUGIN_GROUP] = [broken]
    with pytest.raises(cli.PluginError, match="entry point 'broken' .*ModuleNotFoundError"):
        cli.load_plugins()
    assert cli.load_plugins(entry_points=False) == []


def test_an_interrupted_write_leaves_no_partial_set(photos, tmp_path, monkeypatch):
    """Ctrl-C between an image's output files: none of that image's files stay behind."""
    import liet.inference.decompose as dec

    real, calls = os.replace, []

    def replace_then_interrupt(src, dst):
        calls.append(dst)
        if len(calls) == 4:  # the second image's shade
            raise KeyboardInterrupt
        return real(src, dst)

    monkeypatch.setattr(dec.os, "replace", replace_then_interrupt)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        decompose_files(liet.create_model("baseline_r"),
                        [photos / "odd.png", photos / "rgba.png"], out)
    assert sorted(p.name for p in out.iterdir()) == ["odd_albedo.png", "odd_shade.png"]


@pytest.mark.parametrize("native", [True, False])
def test_cli_precision_auto_follows_the_cpu(native, tmp_path, tiny_liet, capsys, monkeypatch):
    import liet.runtime as runtime

    monkeypatch.setattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", lambda: native)
    seen = []
    monkeypatch.setattr(runtime.torch, "autocast", lambda **kw: seen.append(kw["dtype"]) or
                        contextlib.nullcontext())
    write_image(tmp_path / "in" / "a.png", torch.rand(3, 24, 28))
    rc = main(["decompose", str(tmp_path / "in"), "--checkpoint", str(tiny_liet), "--out",
               str(tmp_path / "out"), "--precision", "auto", "--device", "cpu"])
    assert rc == 0, capsys.readouterr().err
    assert seen == ([torch.bfloat16] if native else [])  # fp32: no autocast at all
    assert _shape(tmp_path / "out" / "a_albedo.png") == (24, 28, 3)
