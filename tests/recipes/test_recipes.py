"""End-to-end runs of the three recipes at tiny sizes on a tiny synthetic dataset."""

from __future__ import annotations

import math
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

import liet
from liet.data import PairedDataset
from liet.train import NonFiniteLossError, main
from liet.train.logging import read_log
from tests.train._helpers import CONFIGS, RECIPES, REPO, tiny_overrides

TERMS = {
    "usi3d": ("adv", "img", "sty", "cnt", "cyc", "phy", "kld", "smooth"),
    "iid_li": ("adv", "img", "sty", "cnt", "cyc", "phy", "kld", "smooth", "ic", "dense"),
    "liet": ("adv", "img", "sty", "cnt", "kld", "vgg", "phy", "aa"),
}
EXTRA = {"liet": {"loss.vgg_pretrained": False}}  # a random VGG: no weights can be downloaded


def run(name, data, run_dir, iters=2, **extra):
    over = tiny_overrides(data, run_dir, iters, **{**EXTRA.get(name, {}), **extra})
    return main(name, over)


def printed_command(err: str, prefix: str) -> list[str]:
    """The arguments after the script of the command a run printed after ``prefix``."""
    line = next(ln for ln in err.splitlines() if prefix in ln)
    words = shlex.split(line.split(prefix, 1)[1])
    assert words[0] == "python" and words[1].endswith("recipes/usi3d.py"), words
    assert (REPO / "recipes" / "usi3d.py").samefile(words[1]) or os.path.isfile(words[1])
    return words[2:]


def losses(records):
    """The loss records by step, without timings."""
    return {r["step"]: {k: v for k, v in r.items() if k.startswith(("g/", "d/", "lr/"))}
            for r in records if "g/total" in r}


@pytest.mark.parametrize("name", ["usi3d", "iid_li", "liet"])
def test_smoke(name, tiny_data, tmp_path):
    run_dir = tmp_path / "run"
    assert run(name, tiny_data, run_dir, iters=2, image_every=2) == 0
    records = read_log(run_dir / "log.jsonl")
    assert [r["step"] for r in records] == [1, 2]
    for r in records:
        for key in [*(f"g/{t}" for t in TERMS[name]), "g/total", "d/adv", "d/total", "lr/g", "lr/d"]:
            assert key in r and math.isfinite(r[key]), key
    assert (run_dir / "config.yaml").is_file() and (run_dir / "images/step_0000002.png").is_file()
    model = liet.load_model(run_dir / "checkpoints/model.safetensors")
    assert model.config["name"] == name and model.config["dim"] == 8
    item = PairedDataset(tiny_data, "test")[0]
    albedo, shade = model.decompose(item["image"][None], item["lidar"][None], item["mask"][None])
    assert albedo.shape == shade.shape == (1, 3, 64, 80)
    assert torch.isfinite(albedo).all() and 0 <= albedo.min() and albedo.max() <= 1


class Killed(Exception):
    pass


@pytest.mark.parametrize("name", ["usi3d", "liet"])
def test_exact_resume(name, tiny_data, tmp_path, monkeypatch):
    from liet.train.trainer import GANTrainer

    ref_dir, cut_dir = tmp_path / "ref", tmp_path / "cut"
    assert run(name, tiny_data, ref_dir, iters=4, save_every=2) == 0

    def kill_after_3(self, step):
        if step == 3:
            raise Killed  # dies after step 3 was logged, one step past the checkpoint
    monkeypatch.setattr(GANTrainer, "after_step", kill_after_3)
    with pytest.raises(Killed):
        run(name, tiny_data, cut_dir, iters=4, save_every=2)
    assert [r["step"] for r in read_log(cut_dir / "log.jsonl")] == [1, 2, 3]
    monkeypatch.undo()
    assert run(name, tiny_data, cut_dir, iters=4, save_every=2, resume="auto") == 0

    ref, cut = losses(read_log(ref_dir / "log.jsonl")), losses(read_log(cut_dir / "log.jsonl"))
    assert sorted(cut) == [1, 2, 3, 4]
    for step in ref:
        assert ref[step].keys() == cut[step].keys()
        for key, v in ref[step].items():
            assert cut[step][key] == pytest.approx(v, rel=1e-6, abs=1e-9), (step, key)
    a = liet.load_model(ref_dir / "checkpoints/model.safetensors").state_dict()
    b = liet.load_model(cut_dir / "checkpoints/model.safetensors").state_dict()
    assert all(torch.allclose(a[k], b[k], atol=1e-6) for k in a)


def test_the_training_clock_is_checkpointed_and_adds_up_over_sessions(tiny_data, tmp_path):
    """``train_seconds`` in ``resume.pt`` (and ``time/train_s`` in the log) is the loop's own
    wall time to the checkpointed step, carried across a resume: it never exceeds the
    sessions' wall time, grows in the second session, and the log's clock only rises."""
    run_dir = tmp_path / "run"
    t0 = time.perf_counter()
    assert run("usi3d", tiny_data, run_dir, iters=2, save_every=1) == 0
    wall_1 = time.perf_counter() - t0
    resume = run_dir / "checkpoints/resume.pt"
    first = torch.load(resume, weights_only=True)["train_seconds"]
    assert 0 < first < wall_1
    t0 = time.perf_counter()
    assert run("usi3d", tiny_data, run_dir, iters=4, save_every=1, resume="auto") == 0
    wall_2 = time.perf_counter() - t0
    final = torch.load(resume, weights_only=True)["train_seconds"]
    assert first < final < first + wall_2
    clock = [r["time/train_s"] for r in read_log(run_dir / "log.jsonl") if "time/train_s" in r]
    assert len(clock) == 4 and clock == sorted(clock) and clock[-1] <= final


def test_nan_stops_naming_the_term_and_keeps_the_checkpoint(tiny_data, tmp_path, monkeypatch):
    from liet.losses import PhysicalLoss

    original = PhysicalLoss.forward
    calls = {"n": 0}

    def poisoned(self, image, albedo, shade):
        calls["n"] += 1
        out = original(self, image, albedo, shade)
        return out * float("nan") if calls["n"] > 2 else out  # USI3D: 2 calls per step

    monkeypatch.setattr(PhysicalLoss, "forward", poisoned)
    run_dir = tmp_path / "run"
    with pytest.raises(NonFiniteLossError, match=r"'g/phy' = nan at step 2") as e:
        run("usi3d", tiny_data, run_dir, iters=3, save_every=1)
    assert e.value.term == "g/phy" and e.value.step == 2
    state = torch.load(run_dir / "checkpoints/resume.pt", weights_only=True)
    assert state["step"] == 1  # the last good checkpoint is kept
    assert read_log(run_dir / "log.jsonl")[-1]["term"] == "g/phy"


def test_full_liet_preset_fails_early_without_vgg_weights(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("LIET_VGG19_WEIGHTS", raising=False)
    run_dir = tmp_path / "run"
    assert main("liet", ["--config", str(CONFIGS / "liet.yaml"), f"run_dir={run_dir}"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("recipes/liet.py: error: loss.vgg_weights is not set") and err.count("\n") == 1
    assert "loss.vgg_pretrained=false" in err
    assert not run_dir.exists()


@pytest.mark.parametrize("override, message", [
    ("model.nosuch=3", "unknown config key 'model.nosuch'"),
    ("data.root=/nonexistent", "data.root: dataset folder not found: /nonexistent"),
    ("data.domains=/nonexistent", "data.domains: no albedo samples under /nonexistent"),
    ("data.test_split=nosuch", "data.test_split: split file not found: "),
    ("resume=/nonexistent/run", "resume=/nonexistent/run: no such run directory or resume file"),
    ("device=cuda:99", "device: device 'cuda:99'"),
])
def test_user_errors_are_one_line_and_leave_no_run_folder(override, message, tiny_data, tmp_path,
                                                          capsys):
    out = tmp_path / "runs"
    key, value = override.split("=", 1)
    over = tiny_overrides(tiny_data, None, 2, out_dir=str(out), eval_every=1, **{key: value})
    assert main("usi3d", over) == 2
    err = capsys.readouterr().err
    assert err.startswith("recipes/usi3d.py: error: ") and err.count("\n") == 1, err
    assert message in err, err
    assert not out.exists()


def test_a_run_dir_holding_a_checkpoint_is_not_overwritten(tiny_data, tmp_path, capsys):
    run_dir = tmp_path / "run"
    assert run("usi3d", tiny_data, run_dir, iters=1) == 0
    before = (run_dir / "checkpoints/resume.pt").stat().st_mtime_ns
    capsys.readouterr()
    assert run("usi3d", tiny_data, run_dir, iters=1) == 2
    assert "already holds a checkpoint: continue it with resume=auto" in capsys.readouterr().err
    assert (run_dir / "checkpoints/resume.pt").stat().st_mtime_ns == before


def test_errors_print_no_traceback(tmp_path, monkeypatch):
    """As a user runs them: the script, one line on stderr, exit 2, nothing written."""
    env = _env()
    env.pop("LIET_VGG19_WEIGHTS", None)
    out = tmp_path / "runs"
    for args, message in ((["--config", str(CONFIGS / "liet_quick.yaml"), "data.root=/nonexistent"],
                           "data.root: dataset folder not found: /nonexistent"),
                          (["--config", str(CONFIGS / "liet.yaml")], "loss.vgg_weights is not set")):
        proc = subprocess.run([sys.executable, str(RECIPES / "liet.py"), *args,
                               f"out_dir={out}", "device=cpu"],
                              cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
        assert message in proc.stderr and proc.stdout == ""
        assert not out.exists()


@pytest.fixture
def terminal_sigint():
    """SIGINT handled as in a terminal (a background job starts with it ignored)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_sigint_saves_the_step_and_prints_the_resume_command(tiny_data, tmp_path, monkeypatch,
                                                             capsys, terminal_sigint):
    from liet.train.trainer import GANTrainer

    run_dir = tmp_path / "run"

    def ctrl_c_at_2(self, step):
        if step == 2:
            os.kill(os.getpid(), signal.SIGINT)
    monkeypatch.setattr(GANTrainer, "after_step", ctrl_c_at_2)
    assert run("usi3d", tiny_data, run_dir, iters=4, save_every=3) == 130
    monkeypatch.undo()
    err = capsys.readouterr().err
    assert "SIGINT: training stopped after step 2; checkpoint saved" in err
    assert "Traceback" not in err
    state = torch.load(run_dir / "checkpoints/resume.pt", weights_only=True)
    assert state["step"] == 2  # the step in progress, not the last save_every multiple
    args = printed_command(err, "resume with: ")
    assert args == ["--config", str(run_dir / "config.yaml"), f"resume={run_dir}"]
    assert main("usi3d", args) == 0
    assert [r["step"] for r in read_log(run_dir / "log.jsonl")] == [1, 2, 3, 4]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handler restored


def test_a_second_signal_stops_at_once(tiny_data, tmp_path, monkeypatch, capsys):
    from liet.train.trainer import GANTrainer

    def twice(self, step):
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)
    monkeypatch.setattr(GANTrainer, "after_step", twice)
    run_dir = tmp_path / "run"
    assert run("usi3d", tiny_data, run_dir, iters=3, save_every=1) == 130
    err = capsys.readouterr().err
    assert "SIGINT again: training stopped at once during step 2" in err
    assert "resume with: " in err and "Traceback" not in err
    assert torch.load(run_dir / "checkpoints/resume.pt", weights_only=True)["step"] == 1


def test_sigterm_stops_a_running_script_with_a_checkpoint(tiny_data, tmp_path):
    run_dir = tmp_path / "run"
    cmd = [sys.executable, str(RECIPES / "usi3d.py"),
           *tiny_overrides(tiny_data, run_dir, 1000, save_every=0)]
    proc = _start_until_logged(cmd, tmp_path, run_dir, 1)
    try:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    assert "SIGTERM: training stopped after step" in err and "Traceback" not in err
    step = torch.load(run_dir / "checkpoints/resume.pt", weights_only=True)["step"]
    assert step >= 1 and step == read_log(run_dir / "log.jsonl")[-1]["step"]
    assert f"resume={run_dir}" in err.splitlines()[-1]


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_to_the_process_group_spares_the_data_workers(tiny_data, tmp_path, signum):
    """``timeout``, ``kill -- -PGID``, a batch scheduler or Ctrl-C signal every process of
    the run, its DataLoader workers included: the run still finishes its step and saves."""
    run_dir = tmp_path / "run"
    cmd = [sys.executable, str(RECIPES / "usi3d.py"),
           *tiny_overrides(tiny_data, run_dir, 1000, save_every=0, **{"data.num_workers": 1})]
    proc = _start_until_logged(cmd, tmp_path, run_dir, 2, start_new_session=True)
    try:
        workers = _children(proc.pid)
        assert workers, "the run started no DataLoader worker"
        os.killpg(proc.pid, signum)
        _, err = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 128 + signum, err
    name = signal.Signals(signum).name
    assert f"{name}: training stopped after step" in err and "Traceback" not in err, err
    step = torch.load(run_dir / "checkpoints/resume.pt", weights_only=True)["step"]
    assert step >= 2 and step == read_log(run_dir / "log.jsonl")[-1]["step"]
    deadline = time.monotonic() + 30  # the workers went with the run
    while any(map(_running, workers)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(map(_running, workers))


def _start_until_logged(cmd: list[str], cwd: Path, run_dir: Path, steps: int,
                        **popen: object) -> subprocess.Popen:
    """Start a training command and wait until its ``log.jsonl`` holds ``steps`` records."""
    proc = subprocess.Popen(cmd, cwd=cwd, env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **popen)
    deadline = time.monotonic() + 240
    while len(read_log(run_dir / "log.jsonl")) < steps and time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.2)
    return proc


def _stat(pid: int | str) -> list[str] | None:
    """The fields of ``/proc/<pid>/stat`` after the command name (state, parent, ...), or
    ``None`` for a process that is gone (Linux)."""
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None


def _children(pid: int) -> list[int]:
    """The process ids whose parent is ``pid``."""
    return [int(d.name) for d in Path("/proc").glob("[0-9]*")
            if (f := _stat(d.name)) is not None and int(f[1]) == pid]


def _running(pid: int) -> bool:
    """Whether ``pid`` is a process that has not exited (a zombie has)."""
    return (f := _stat(pid)) is not None and f[0] != "Z"


def test_resume_auto_continues_the_newest_run(tiny_data, tmp_path):
    out = tmp_path / "runs"
    common = {"out_dir": str(out)}
    assert run("usi3d", tiny_data, None, iters=1, **common) == 0
    (first,) = list(out.iterdir())
    assert run("iid_li", tiny_data, None, iters=1, **common) == 0  # another recipe's run
    assert run("usi3d", tiny_data, None, iters=2, resume="auto", **common) == 0
    assert len(list(out.iterdir())) == 2 and first.name.startswith("usi3d-")
    assert [r["step"] for r in read_log(first / "log.jsonl")] == [1, 2]


def test_demo(tiny_data, tmp_path, capsys):
    run_dir = tmp_path / "run"
    over = tiny_overrides(tiny_data, run_dir, 1, **{**EXTRA["liet"], "progress": True})
    assert main("liet", [*over, "--demo"]) == 0
    captured = capsys.readouterr()
    out = captured.out
    assert "liet" in out and "retinex" in out and "baseline_s" in out and "whdr" in out
    # progress bars on stderr: training, the final evaluation, the decompositions
    n_test = len(PairedDataset(tiny_data, "test").names)
    for bar in ("run:", "eval liet:", "eval retinex:", "decompose:"):
        assert f"{bar} 100%" in captured.err, (bar, captured.err[-2000:])
    assert f"decompose: 100%|██████████| {n_test}/{n_test}" in captured.err
    names = PairedDataset(tiny_data, "test").names
    for n in names:
        for part in ("input", "albedo", "shade"):
            assert (run_dir / "decompositions" / f"{n}_{part}.png").is_file()
    assert (run_dir / "demo/results.json").is_file()
    evals = [r for r in read_log(run_dir / "log.jsonl") if any(k.startswith("eval/") for k in r)]
    assert len(evals) == 1 and math.isfinite(evals[0]["eval/all/whdr"])


def _env():
    env = {k: v for k, v in os.environ.items() if not k.startswith(("RANK", "WORLD_SIZE",
                                                                    "LOCAL_RANK", "MASTER_"))}
    env["OMP_NUM_THREADS"] = "1"
    return env


def test_torchrun_two_processes_stay_in_sync(tiny_data, tmp_path):
    run_dir = tmp_path / "run"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
           str(RECIPES / "liet.py"),
           *tiny_overrides(tiny_data, run_dir, 2, check_sync=True, **EXTRA["liet"])]
    proc = subprocess.run(cmd, cwd=tmp_path, env=_env(), capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    sums = [(run_dir / f"param_checksum.rank{r}.txt").read_text().strip() for r in (0, 1)]
    assert sums[0] == sums[1] and len(sums[0]) == 64
    records = read_log(run_dir / "log.jsonl")  # rank 0 alone logs
    assert [r["step"] for r in records] == [1, 2]
    model = liet.load_model(run_dir / "checkpoints/model.safetensors")
    from liet.train.distributed import parameter_checksum

    assert parameter_checksum(model) == sums[0]
    state = torch.load(run_dir / "checkpoints/resume.pt", weights_only=True)
    assert state["world_size"] == 2 and len(state["rng"]) == 2


def test_recipes_run_from_any_directory(tmp_path):
    from liet.train.methods import get_method

    for name in ("liet", "usi3d", "iid_li"):
        proc = subprocess.run([sys.executable, str(RECIPES / f"{name}.py"), "--help"],
                              cwd=tmp_path, env=_env(), capture_output=True, text=True,
                              timeout=120)
        assert proc.returncode == 0, proc.stderr
        assert f"recipes/{name}.py" in proc.stdout and "--demo" in proc.stdout
        assert " ".join(get_method(name).examples) in " ".join(proc.stdout.split())
        assert ("loss.aa=0" in proc.stdout) == (name == "liet")
    # without PYTHONPATH too: the script puts its checkout's root where its folder was
    env = {k: v for k, v in _env().items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, str(RECIPES / "usi3d.py"), "--help"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "recipes/usi3d.py" in proc.stdout, proc.stderr
    assert REPO.is_dir()


def test_python_m_liet_train_runs_any_method(tiny_data, tmp_path):
    run_dir = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "liet.train", "iid_li",
                           *tiny_overrides(tiny_data, run_dir, 1)],
                          cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert [r["step"] for r in read_log(run_dir / "log.jsonl")] == [1]
    bad = subprocess.run([sys.executable, "-m", "liet.train", "nosuch"], cwd=tmp_path,
                         env=_env(), capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "unknown method 'nosuch'" in bad.stderr


def test_tensorboard_is_optional(tiny_data, tmp_path):
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        with pytest.raises(RuntimeError, match="pip install 'liet\\[tensorboard\\]'"):
            run("usi3d", tiny_data, tmp_path / "run", iters=1, tensorboard=True)
    else:
        assert run("usi3d", tiny_data, tmp_path / "run", iters=1, tensorboard=True) == 0
        assert (tmp_path / "run" / "tensorboard").is_dir()


def test_time_limit_stops_and_saves(tiny_data, tmp_path, capsys):
    run_dir = tmp_path / "run"
    assert run("usi3d", tiny_data, run_dir, iters=50, save_every=0,
               max_train_minutes=1e-6) == 0
    assert [r["step"] for r in read_log(run_dir / "log.jsonl")] == [1]
    assert torch.load(run_dir / "checkpoints/resume.pt", weights_only=True)["step"] == 1
    # the hint names this run's folder; later runs in the same out_dir do not matter
    assert run("usi3d", tiny_data, tmp_path / "later", iters=1) == 0
    args = printed_command(capsys.readouterr().err, "continue with: ")
    assert args == ["--config", str(run_dir / "config.yaml"), f"resume={run_dir}"]
    assert main("usi3d", args) == 0  # the same time limit: one more step
    assert [r["step"] for r in read_log(run_dir / "log.jsonl")] == [1, 2]
    assert "resume: python " in (run_dir / "config.yaml").read_text().splitlines()[1]


@pytest.mark.parametrize("fused", [True, False])
def test_fused_adam_is_the_default_and_can_be_switched_off(tiny_data, tmp_path, monkeypatch, fused):
    from liet.train.trainer import GANTrainer

    seen = {}

    def record(self, step):
        seen["g"] = self.opt_g.defaults.get("fused")
        seen["d"] = self.opt_d.defaults.get("fused")
    monkeypatch.setattr(GANTrainer, "after_step", record)
    extra = {} if fused else {"optim.fused": False}
    assert run("usi3d", tiny_data, tmp_path / "run", iters=1, **extra) == 0
    assert bool(seen["g"]) is fused and bool(seen["d"]) is fused


def test_fused_and_loop_adam_train_alike(tiny_data, tmp_path):
    """The fused kernel changes float rounding only: the same run's losses agree."""
    assert run("usi3d", tiny_data, tmp_path / "a", iters=3) == 0
    assert run("usi3d", tiny_data, tmp_path / "b", iters=3, **{"optim.fused": False}) == 0
    a, b = losses(read_log(tmp_path / "a/log.jsonl")), losses(read_log(tmp_path / "b/log.jsonl"))
    for step in a:
        for key, v in a[step].items():
            assert b[step][key] == pytest.approx(v, rel=1e-3, abs=1e-6), (step, key)


@pytest.mark.parametrize("native, expected", [(True, "bf16"), (False, "fp32")])
def test_precision_auto_runs_and_names_what_it_resolved_to(native, expected, tiny_data, tmp_path,
                                                           monkeypatch, capsys):
    monkeypatch.setattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", lambda: native)
    run_dir = tmp_path / "run"
    assert run("usi3d", tiny_data, run_dir, iters=1, precision="auto", device="cpu") == 0
    assert f"| precision {expected} (auto) |" in capsys.readouterr().err
    assert "precision: auto" in (run_dir / "config.yaml").read_text()  # the config as given


def test_the_quick_presets_pick_their_precision_per_machine():
    from liet.train import get_method

    for name in ("usi3d", "iid_li", "liet"):
        method = get_method(name)
        assert method.load_config(CONFIGS / f"{name}_quick.yaml", []).precision == "auto", name
