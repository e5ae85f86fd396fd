"""Atomic files, RNG states, resume-file discovery and log truncation."""

from __future__ import annotations

import json
import os
import random

import numpy as np
import pytest
import torch

from liet.train.checkpoint import (
    atomic_save,
    atomic_write_text,
    capture_rng_state,
    find_latest_resume,
    load_resume_state,
    resolve_resume,
    restore_rng_state,
    save_resume_state,
)
from liet.train.logging import read_log, truncate_log


def _draw():
    return torch.rand(3).tolist(), np.random.rand(3).tolist(), [random.random() for _ in range(3)]


def test_rng_state_round_trip_loads_weights_only(tmp_path):
    torch.manual_seed(1)
    np.random.seed(2)
    random.seed(3)
    np.random.randn()  # leaves a cached gaussian in numpy's state
    state = capture_rng_state()
    expected = _draw()
    save_resume_state(tmp_path / "r.pt", {"rng": [state], "step": 3})
    loaded = load_resume_state(tmp_path / "r.pt")  # torch.load(weights_only=True)
    assert loaded["step"] == 3
    restore_rng_state(loaded["rng"][0])
    assert _draw() == expected


def test_atomic_writes_leave_no_temporary_files(tmp_path):
    atomic_write_text(tmp_path / "a.txt", "one")
    atomic_write_text(tmp_path / "a.txt", "two")
    atomic_save({"x": torch.ones(2)}, tmp_path / "b.pt")
    assert (tmp_path / "a.txt").read_text() == "two"
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "b.pt"]


def test_a_failed_write_keeps_the_old_file(tmp_path):
    atomic_write_text(tmp_path / "a.txt", "old")

    class Unpicklable:
        def __reduce__(self):
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        atomic_save(Unpicklable(), tmp_path / "a.txt")
    assert (tmp_path / "a.txt").read_text() == "old"
    assert os.listdir(tmp_path) == ["a.txt"]


def test_resume_resolution(tmp_path):
    assert resolve_resume(None, tmp_path) is None
    assert resolve_resume("auto", tmp_path / "none") is None
    old, new = tmp_path / "run-a", tmp_path / "run-b"
    for run in (old, new):
        save_resume_state(run / "checkpoints" / "resume.pt", {"step": 1})
    os.utime(old / "checkpoints" / "resume.pt", (1, 1))
    assert find_latest_resume(tmp_path) == new / "checkpoints" / "resume.pt"
    assert resolve_resume("auto", tmp_path) == new / "checkpoints" / "resume.pt"
    assert resolve_resume(str(old), tmp_path) == old / "checkpoints" / "resume.pt"
    assert resolve_resume("auto", tmp_path, prefix="run-a") == old / "checkpoints" / "resume.pt"
    assert resolve_resume("auto", tmp_path, prefix="liet-") is None
    with pytest.raises(FileNotFoundError, match="no such run directory"):
        resolve_resume(str(tmp_path / "missing"), tmp_path)
    with pytest.raises(FileNotFoundError, match="no checkpoints/resume.pt"):
        resolve_resume(str(tmp_path), tmp_path)
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(RuntimeError, match="cannot read resume file"):
        load_resume_state(tmp_path / "bad.pt")


def test_truncate_log_drops_later_steps_and_torn_lines(tmp_path):
    path = tmp_path / "log.jsonl"
    lines = [json.dumps({"step": s, "g/total": float(s)}) for s in (1, 2, 3, 4)]
    path.write_text("\n".join(lines) + '\n{"step": 5, "g/to')
    truncate_log(path, 2)
    assert [r["step"] for r in read_log(path)] == [1, 2]
