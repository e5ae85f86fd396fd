"""liet.threads: the OpenMP settings a run gets from its thread count (decided before torch)."""

from __future__ import annotations

import subprocess
import sys
import warnings

import pytest

from liet.threads import configure_threads, thread_environment, threads_from_argv
from tests.train._helpers import CONFIGS, REPO


def test_one_thread_sleeps_and_several_threads_keep_the_default():
    assert thread_environment(1, {}) == {"OMP_WAIT_POLICY": "PASSIVE", "OMP_NUM_THREADS": "1"}
    assert thread_environment(2, {}) == {"OMP_NUM_THREADS": "2"}
    assert thread_environment(0, {}) == {}  # torch's default: one thread per core


def test_the_environment_wins():
    env = {"OMP_WAIT_POLICY": "ACTIVE", "OMP_NUM_THREADS": "4"}
    assert thread_environment(1, env) == {}
    assert configure_threads(1, env) == {} and env == {"OMP_WAIT_POLICY": "ACTIVE",
                                                       "OMP_NUM_THREADS": "4"}


def test_configure_sets_only_what_it_returns():
    env: dict[str, str] = {"OTHER": "x"}
    assert configure_threads(1, env) == {"OMP_WAIT_POLICY": "PASSIVE", "OMP_NUM_THREADS": "1"}
    assert env == {"OTHER": "x", "OMP_WAIT_POLICY": "PASSIVE", "OMP_NUM_THREADS": "1"}
    assert configure_threads(None, env) == {}


@pytest.mark.parametrize("bad", [-1, 1.5, "2", True])
def test_bad_thread_counts_are_errors(bad):
    with pytest.raises(ValueError, match="threads"):
        thread_environment(bad, {})


def test_thread_count_from_the_command_line_and_the_config(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("iters: 3\nthreads: 2\n")
    assert threads_from_argv(["--config", str(cfg)]) == 2
    assert threads_from_argv([f"--config={cfg}", "threads=1"]) == 1   # the override wins
    assert threads_from_argv(["threads=3", "threads=1"]) == 1           # the last one wins
    assert threads_from_argv(["--config", str(tmp_path / "none.yaml")], default=0) == 0
    (tmp_path / "bad.yaml").write_text("threads: [1\n")
    assert threads_from_argv(["--config", str(tmp_path / "bad.yaml")], default=5) == 5
    assert threads_from_argv(["threads=x"], default=7) == 7
    # the quick presets run on one thread
    assert threads_from_argv(["--config", str(CONFIGS / "liet_quick.yaml")]) == 1


def test_warns_when_torch_is_already_loaded(monkeypatch):
    import os

    import torch  # noqa: F401 - loaded, as in this test process

    env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "OMP_NUM_THREADS")}
    monkeypatch.setattr(os, "environ", env)  # this process's environment stays as it was
    with pytest.warns(RuntimeWarning, match="already imported"):
        configure_threads(1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        configure_threads(1)  # nothing left to set: no warning


def test_a_fresh_process_runs_with_the_chosen_settings():
    code = ("import os, sys; import liet.threads as t; assert 'torch' not in sys.modules; "
            "t.configure_threads(1); import torch; "
            "print(os.environ['OMP_WAIT_POLICY'], torch.get_num_threads())")
    import os

    env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "OMP_NUM_THREADS")}
    env["PYTHONPATH"] = str(REPO)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True, cwd=str(REPO)).stdout.split()
    assert out == ["PASSIVE", "1"]
