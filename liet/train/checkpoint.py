"""Checkpoints of a training run: model weights, the resume file and where to find them.

A run directory holds ``checkpoints/``:

- ``model.safetensors``: the latest weights, written by :func:`liet.save_model` and loadable
  with :func:`liet.load_model` alone (the deliverable; ``liet decompose`` reads it).
- ``resume.pt``: everything needed to continue exactly (:func:`save_resume_state`): model
  and optimiser state, the two LR schedulers, the step, every process's RNG states
  (torch, CUDA, numpy, python), the data position and the config as run. It carries its
  own copy of the weights so it is self-consistent even if a kill falls between the two
  writes; it holds only tensors and plain Python values, so it loads with
  ``torch.load(weights_only=True)``.

Both files are written atomically: to a temporary file in the same folder, flushed and
fsynced, then moved over the old one with :func:`os.replace`. A run killed at any moment
leaves either the old or the new checkpoint, never a torn one.
"""

from __future__ import annotations

import os
import random
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from liet.models import save_model

__all__ = [
    "CHECKPOINT_DIR",
    "MODEL_FILE",
    "RESUME_FILE",
    "atomic_save",
    "atomic_write_bytes",
    "atomic_write_text",
    "capture_rng_state",
    "find_latest_resume",
    "load_resume_state",
    "resolve_resume",
    "restore_rng_state",
    "run_dir_of_resume",
    "save_model_atomic",
    "save_resume_state",
]

CHECKPOINT_DIR = "checkpoints"
MODEL_FILE = "model.safetensors"
RESUME_FILE = "resume.pt"
RESUME_FORMAT = 1


def _atomic(path: str | os.PathLike, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then move it to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    _atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    _atomic(path, lambda tmp: tmp.write_bytes(data))


def atomic_save(obj: Any, path: str | os.PathLike) -> None:
    """``torch.save(obj, path)`` atomically."""
    _atomic(path, lambda tmp: torch.save(obj, tmp))


def save_model_atomic(model: torch.nn.Module, path: str | os.PathLike) -> None:
    """:func:`liet.save_model` to a temporary file, then :func:`os.replace` onto ``path``."""
    _atomic(path, lambda tmp: save_model(model, tmp))


# --------------------------------------------------------------------------- RNG
def capture_rng_state() -> dict[str, Any]:
    """This process's torch, CUDA, numpy and python RNG states as tensors and plain values."""
    np_state = np.random.get_state()
    py_state = random.getstate()
    state: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": {
            "algorithm": str(np_state[0]),
            "keys": torch.from_numpy(np.asarray(np_state[1], dtype=np.int64)),
            "pos": int(np_state[2]),
            "has_gauss": int(np_state[3]),
            "cached_gaussian": float(np_state[4]),
        },
        "python": {
            "version": int(py_state[0]),
            "internal": torch.tensor(py_state[1], dtype=torch.int64),
            "gauss_next": py_state[2],
        },
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng_state(state: dict[str, Any]) -> None:
    """Inverse of :func:`capture_rng_state`."""
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state(
        (n["algorithm"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"],
         n["cached_gaussian"])
    )
    p = state["python"]
    random.setstate((p["version"], tuple(int(v) for v in p["internal"].tolist()), p["gauss_next"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


# --------------------------------------------------------------------------- resume file
def save_resume_state(path: str | os.PathLike, state: dict[str, Any]) -> None:
    """Write a resume file atomically (``state`` from the trainer, see the module doc)."""
    atomic_save({"format": RESUME_FORMAT, **state}, path)


def load_resume_state(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> dict:
    """Read a resume file with ``weights_only=True``; errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no resume file at {path}")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:  # pickle / zip errors of a foreign or corrupt file
        raise RuntimeError(f"cannot read resume file {path}: {e}") from e
    if not isinstance(state, dict) or state.get("format") != RESUME_FORMAT:
        raise RuntimeError(f"{path} is not a liet resume file (format {RESUME_FORMAT})")
    return state


def _resume_file_of(run_dir: Path) -> Path:
    return run_dir / CHECKPOINT_DIR / RESUME_FILE


def find_latest_resume(out_dir: str | os.PathLike, prefix: str = "") -> Path | None:
    """The newest resume file of ``out_dir`` itself or of its run directories whose names
    start with ``prefix`` (e.g. ``"liet-"``), if any."""
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        return None
    candidates = [_resume_file_of(out_dir)]
    candidates += [_resume_file_of(p) for p in out_dir.iterdir()
                   if p.is_dir() and p.name.startswith(prefix)]
    existing = [c for c in candidates if c.is_file()]
    if not existing:
        return None
    return max(existing, key=lambda c: (c.stat().st_mtime_ns, str(c)))


def resolve_resume(resume: str | None, out_dir: str | os.PathLike, prefix: str = "") -> Path | None:
    """The resume file meant by the ``resume`` config key (see :class:`TrainConfig`).

    ``None`` -> ``None``; ``"auto"`` -> the newest in ``out_dir`` (of the run directories
    named ``<prefix>*``) or ``None``; a run
    directory -> its ``checkpoints/resume.pt``; a file -> itself (it must exist).
    """
    if resume is None or resume == "":
        return None
    if resume == "auto":
        return find_latest_resume(out_dir, prefix)
    path = Path(resume).expanduser()
    if path.is_dir():
        for candidate in (_resume_file_of(path), path / RESUME_FILE):
            if candidate.is_file():
                return candidate
        raise FileNotFoundError(f"resume={resume}: no {CHECKPOINT_DIR}/{RESUME_FILE} in {path}")
    if not path.is_file():
        raise FileNotFoundError(f"resume={resume}: no such run directory or resume file")
    return path


def run_dir_of_resume(resume_file: Path) -> Path:
    """The run directory a resume file belongs to."""
    parent = resume_file.parent
    return parent.parent if parent.name == CHECKPOINT_DIR else parent
