"""What a run writes while it trains: a JSONL log, optional TensorBoard, a tqdm bar.

Only rank 0 logs (:class:`RunLogger` with ``enabled=False`` is a no-op on the others).
``log.jsonl`` has one JSON object per line: ``{"step": s, "time": t, <name>: value}``
where names are ``g/<term>`` and ``d/<term>`` (each objective term, unweighted, plus
``g/total`` and ``d/total``, the weighted sums that were optimised), ``lr/g``, ``lr/d``,
and ``eval/<figure>`` for the periodic evaluations. Non-finite values are written as
strings (``"nan"``, ``"inf"``) so every line stays valid JSON.

On resume, :func:`truncate_log` drops the lines of steps after the checkpoint (and a
torn last line), so the log of an interrupted and resumed run reads exactly like that of
an uninterrupted one.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

from .checkpoint import atomic_write_text

__all__ = ["LOG_FILE", "RunLogger", "read_log", "truncate_log"]

LOG_FILE = "log.jsonl"


def _jsonable(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return v


def read_log(path: str | os.PathLike) -> list[dict[str, Any]]:
    """The records of a ``log.jsonl`` (a torn last line is skipped)."""
    out = []
    p = Path(path)
    if not p.is_file():
        return out
    for line in p.read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict):
            out.append(rec)
    return out


def truncate_log(path: str | os.PathLike, last_step: int) -> None:
    """Keep only the valid records with ``step <= last_step`` (atomically)."""
    p = Path(path)
    if not p.is_file():
        return
    kept = [r for r in read_log(p) if int(r.get("step", -1)) <= last_step]
    atomic_write_text(p, "".join(json.dumps(r) + "\n" for r in kept))


class RunLogger:
    """JSONL + TensorBoard + tqdm for one run (active on rank 0 only).

    Args:
        run_dir: where ``log.jsonl`` (and ``tensorboard/``) go.
        enabled: ``False`` on ranks other than 0: every method does nothing.
        total: the run's total steps (for the progress bar).
        initial: the step the run starts from (after a resume).
        tensorboard: also write TensorBoard scalars (lazy import; needs ``tensorboard``).
        progress: show a tqdm bar on stderr.
    """

    def __init__(
        self,
        run_dir: Path,
        enabled: bool,
        total: int,
        initial: int = 0,
        tensorboard: bool = False,
        progress: bool = True,
    ) -> None:
        self.enabled = enabled
        self.path = Path(run_dir) / LOG_FILE
        self._file = None
        self._tb = None
        self._bar = None
        if not enabled:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("a", encoding="utf-8")
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError as e:  # pragma: no cover - depends on the environment
                raise RuntimeError(
                    "tensorboard=true needs the tensorboard package: pip install 'liet[tensorboard]'"
                ) from e
            self._tb = SummaryWriter(str(Path(run_dir) / "tensorboard"), purge_step=initial + 1)
        if progress:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=total, initial=initial, dynamic_ncols=True, file=sys.stderr,
                             desc=Path(run_dir).name, unit="it")

    def log(self, step: int, values: dict[str, float]) -> None:
        """Append one record (and TensorBoard scalars) for ``step``."""
        if not self.enabled:
            return
        rec = {"step": int(step), "time": round(time.time(), 3)}
        rec.update({k: _jsonable(float(v)) for k, v in values.items()})
        assert self._file is not None
        self._file.write(json.dumps(rec) + "\n")
        self._file.flush()
        if self._tb is not None:
            for k, v in values.items():
                self._tb.add_scalar(k, float(v), step)

    def event(self, step: int, **fields: Any) -> None:
        """Append a record of non-numeric ``fields`` (e.g. ``error=...``) for ``step``."""
        if not self.enabled:
            return
        assert self._file is not None
        rec = {"step": int(step), "time": round(time.time(), 3), **fields}
        self._file.write(json.dumps(rec, default=str) + "\n")
        self._file.flush()

    def progress(self, step: int, postfix: dict[str, float] | None = None) -> None:
        """Move the bar to ``step`` and show ``postfix`` (e.g. the current losses)."""
        if self._bar is None:
            return
        self._bar.update(step - self._bar.n)
        if postfix:
            self._bar.set_postfix({k: f"{v:.4g}" for k, v in postfix.items()}, refresh=False)

    def write(self, message: str) -> None:
        """Print a line without breaking the bar."""
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.write(message, file=sys.stderr)
        else:
            print(message, file=sys.stderr, flush=True)

    def close_progress(self) -> None:
        """Close the progress bar (training is over)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def close(self) -> None:
        self.close_progress()
        if self._tb is not None:
            self._tb.close()
            self._tb = None
        if self._file is not None:
            self._file.close()
            self._file = None
