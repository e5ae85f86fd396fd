"""The study's runs: entries expanded over sensor modes and seeds, their folders and status,
and the queue that trains them side by side (used by ``benchmarks/reproduce.py``).

An :class:`Entry` is one row of the study's tables: a method, its overrides of the method's
quick preset, the sensor modes and number of seeds it runs with, and the group (table) it
belongs to. :func:`plan` expands entries into :class:`Run` s, one per (entry, mode, seed),
each with its folder ``<out>/runs/<entry>/<mode>/seed<k>``; an entry whose method ignores
the LiDAR is trained once per seed and filed under the mode ``any``.

A run folder holds the recipe's output (``config.yaml``, ``log.jsonl``, ``checkpoints/``)
plus what the driver writes:

- ``STUDY.json``: the entry, the settings that define the run and their fingerprint
  (:func:`fingerprint`). A run whose recorded ``config.yaml`` differs from what its entry
  resolves to now (the preset and the entry's overrides: :func:`recorded_differences`), or
  without a ``config.yaml`` whose fingerprint no longer matches, is *stale* and is never
  reused silently;
- ``train.log``: the recipe's output;
- ``sessions.jsonl``: one record per training session (a resumed run has several): wall
  seconds, exit code, steps reached, threads, parallel jobs, load average at start and end;
- ``DONE``: the run is finished: its training seconds (:func:`train_seconds`: the recipe's
  own clock in its last checkpoint, which survives a killed driver; else the sessions'
  total), the sessions' total seconds, steps, iterations asked for,
  threads, parallel jobs, load averages at the start of the first and the end of the last
  session, device and machine.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "ANY_MODE",
    "Entry",
    "Run",
    "fingerprint",
    "merge_overrides",
    "plan",
    "read_done",
    "run_status",
    "train_command",
    "train_runs",
]

#: The mode folder of runs of methods that ignore the LiDAR (trained once for every mode).
ANY_MODE = "any"
#: Keys that say how a run is carried out, not what it trains: left out of the fingerprint
#: (the iterations are compared separately: a larger ``iters`` extends a finished run).
RUN_CONTROL_KEYS = frozenset({
    "iters", "max_train_minutes", "seed", "threads", "run_dir", "out_dir", "resume",
    "progress", "image_every", "eval_every", "save_every", "log_every", "tensorboard",
    "device", "check_sync", "data.root", "data.lidar", "data.num_workers",
})


@dataclass(frozen=True)
class Entry:
    """One row of the study: a method trained with overrides of its quick preset.

    Attributes:
        name: the row's name (its folder under ``<out>/runs``).
        method: the registered training method (``liet.train.methods``).
        overrides: ``key=value`` overrides of the method's ``preset``.
        group: the table the row belongs to (``--groups`` selects groups).
        headline: a headline entry (trained first, with :attr:`seeds` seeds on every
            ``--modes``); other entries are ablations (``--ablation-seeds`` seeds on
            ``--ablation-modes``) unless :attr:`seeds` / :attr:`modes` say otherwise.
        seeds: number of seeds (``None``: the ablation default).
        modes: the sensor modes it runs on (``None``: the study's modes of its kind).
        base: the entry this one changes (tests check that the change is effective).
        lidar_free: the method ignores the LiDAR: one run per seed, shown for every mode.
        preset: the method's preset role the overrides apply to.
    """

    name: str
    method: str
    overrides: tuple[str, ...] = ()
    group: str = "table1"
    headline: bool = False
    seeds: int | None = None
    modes: tuple[str, ...] | None = None
    base: str | None = None
    lidar_free: bool = False
    preset: str = "quick"


@dataclass(frozen=True)
class Run:
    """One training run of an entry: (entry, mode, seed) and its folder.

    ``mode`` is :data:`ANY_MODE` for a LiDAR-free entry; ``data_mode`` is then the mode
    whose dataset it trains and is scored on (the images are the same in every mode).
    """

    entry: Entry
    mode: str
    seed: int
    run_dir: Path
    data_mode: str

    @property
    def key(self) -> str:
        return f"{self.entry.name}/{self.mode}/seed{self.seed}"


def plan(entries: Sequence[Entry], out: Path, modes: Sequence[str],
         ablation_modes: Sequence[str], seeds: Sequence[int] | None,
         ablation_seeds: int | Sequence[int]) -> list[Run]:
    """Every run of ``entries``, ordered so that headline entries and low seeds go first
    (headline before ablation, then seed, then mode, then the entries' order).

    Args:
        entries: the selected entries.
        out: the study folder (runs go to ``<out>/runs/<entry>/<mode>/seed<k>``).
        modes: the modes of headline entries (and of entries with their own seed count).
        ablation_modes: the modes of the other entries.
        seeds: the seeds of the headline entries (``None``: ``0..entry.seeds-1``); other
            entries with their own count run seeds ``0..entry.seeds-1``.
        ablation_seeds: the seeds of the other entries: a count ``n`` (seeds ``0..n-1``) or
            the seeds themselves.
    """
    runs = []
    for index, entry in enumerate(entries):
        own = entry.headline or entry.seeds is not None
        entry_modes = entry.modes or (modes if own else ablation_modes)
        if entry.headline and seeds is not None:
            entry_seeds: Sequence[int] = seeds
        elif entry.seeds is not None:
            entry_seeds = range(entry.seeds)
        else:
            entry_seeds = (range(ablation_seeds) if isinstance(ablation_seeds, int)
                           else ablation_seeds)
        run_modes = [ANY_MODE] if entry.lidar_free else list(entry_modes)
        for seed in entry_seeds:
            for m_index, mode in enumerate(run_modes):
                run_dir = out / "runs" / entry.name / mode / f"seed{seed}"
                data_mode = entry_modes[0] if mode == ANY_MODE else mode
                runs.append((not entry.headline, seed, m_index, index,
                             Run(entry, mode, seed, run_dir, data_mode)))
    runs.sort(key=lambda r: r[:4])
    return [r[-1] for r in runs]


def merge_overrides(items: Iterable[str]) -> dict[str, str]:
    """``key=value`` items by key, a later item replacing an earlier one (recipes reject
    a key given twice)."""
    merged: dict[str, str] = {}
    for item in items:
        key = item.split("=", 1)[0]
        merged.pop(key, None)
        merged[key] = item
    return merged


def run_settings(entry: Entry, extra: Sequence[str]) -> list[str]:
    """The overrides that define what ``entry`` trains (the run-control keys left out)."""
    merged = merge_overrides([*entry.overrides, *extra])
    return sorted(v for k, v in merged.items() if k not in RUN_CONTROL_KEYS)


def fingerprint(entry: Entry, extra: Sequence[str]) -> str:
    """A short digest of the method, preset and the settings of :func:`run_settings`."""
    text = json.dumps([entry.method, entry.preset, run_settings(entry, extra)])
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def train_command(run: Run, iters: int, minutes: float | None, threads: int,
                  eval_every: int, extra: Sequence[str],
                  data_roots: Mapping[str, Path] | None = None) -> list[str]:
    """The recipe command line of ``run``.

    The dataset: ``data.root=<dir>`` when ``data_roots`` names one for the run's data
    mode, else ``data.lidar=<mode>`` (the embedded dataset of that mode). A key given
    again later (the entry's overrides, then ``extra``) replaces the earlier value.
    """
    from liet.train.methods import get_method

    method = get_method(run.entry.method)
    root = (data_roots or {}).get(run.data_mode)
    data = [f"data.root={root}"] if root is not None else [f"data.lidar={run.data_mode}"]
    items = [f"iters={iters}", f"max_train_minutes={'null' if not minutes else minutes}",
             f"seed={run.seed}", f"threads={threads}", f"run_dir={run.run_dir}",
             "progress=false", "image_every=0", f"eval_every={max(1, eval_every)}",
             "resume=auto",  # a new run, or the interrupted one continued from its checkpoint
             *data, *run.entry.overrides, *extra]
    launch = ([str(method.script)] if method.script is not None
              else ["-m", "liet.train", run.entry.method])
    return [sys.executable, *launch, "--config", str(method.preset_path(run.entry.preset)),
            *merge_overrides(items).values()]


# --------------------------------------------------------------------------- status
def read_done(run_dir: Path) -> dict | None:
    """The run's ``DONE`` record (``None``: not finished)."""
    path = run_dir / "DONE"
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError:
        return {}


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return {}


def _flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, Mapping):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def recorded_differences(run: Run, extra: Sequence[str]) -> list[str] | None:
    """The settings (dotted keys) in which the run's own ``config.yaml`` differs from what
    its entry resolves to now: the method's preset with the entry's overrides and ``extra``.

    Run-control keys are left out, and so are keys the run does not record (added to the
    configs since) unless the entry sets them. ``None``: no readable ``config.yaml``.
    """
    import yaml

    from liet.train.config import config_to_dict, parse_overrides
    from liet.train.methods import get_method

    try:
        recorded = yaml.safe_load((run.run_dir / "config.yaml").read_text())
    except (OSError, yaml.YAMLError):
        return None
    if not isinstance(recorded, Mapping):
        return None
    settings = run_settings(run.entry, extra)
    method = get_method(run.entry.method)
    wanted = _flatten(config_to_dict(method.load_config(method.preset_path(run.entry.preset),
                                                        settings)))
    have = _flatten(recorded)
    explicit = set(parse_overrides(settings))
    return sorted(k for k, v in wanted.items() if k not in RUN_CONTROL_KEYS and (
        (k in have and have[k] != v) or (k not in have and k in explicit)))


def run_status(run: Run, iters: int, minutes: float | None, extra: Sequence[str]) -> str:
    """What the driver does with ``run``:

    - ``"done"``: finished with these settings (reused);
    - ``"extend"``: finished, but with fewer iterations than asked now (or stopped by a
      smaller wall-clock cap): resumed to the new budget;
    - ``"resume"``: interrupted (a checkpoint, no ``DONE``): resumed;
    - ``"new"``: nothing yet;
    - ``"stale"``: trained with other settings than the entry's now: the run's own
      ``config.yaml`` against what the entry resolves to now
      (:func:`recorded_differences`), so that a preset's change is seen and a setting
      merely written out is not; without a ``config.yaml``, the stored fingerprint.
    """
    study = _read_json(run.run_dir / "STUDY.json")
    done = read_done(run.run_dir)
    differences = recorded_differences(run, extra)
    if differences is None:
        have = (done or {}).get("fingerprint") or study.get("fingerprint")
        if have is not None and have != fingerprint(run.entry, extra):
            return "stale"
    elif differences:
        return "stale"
    if done is not None:
        steps = done.get("steps") or 0
        if steps >= iters:
            return "done"
        if (done.get("iters") or 0) < iters:
            return "extend"
        cap = done.get("max_train_minutes")
        if cap and (not minutes or minutes > cap):
            return "extend"
        return "done"  # stopped by the same wall-clock cap: that is its budget
    if (run.run_dir / "checkpoints" / "resume.pt").is_file():
        return "resume"
    return "new"


def set_aside(run: Run) -> Path:
    """Move a stale run's folder to ``seed<k>.stale-<time>`` (kept, never deleted)."""
    target = run.run_dir.with_name(f"{run.run_dir.name}.stale-{time.strftime('%Y%m%d-%H%M%S')}")
    shutil.move(str(run.run_dir), str(target))
    return target


# --------------------------------------------------------------------------- training
def last_step(run_dir: Path) -> int | None:
    """The last step recorded in the run's ``log.jsonl``."""
    log = run_dir / "log.jsonl"
    if not log.is_file():
        return None
    step = None
    for line in log.read_text().splitlines():
        try:
            step = json.loads(line).get("step", step)
        except (json.JSONDecodeError, AttributeError):
            continue
    return step


def train_seconds(run_dir: Path) -> float | None:
    """The wall seconds the recipe's training loop took to reach its last checkpoint, summed
    over its sessions (``train_seconds`` of ``checkpoints/resume.pt``); ``None`` for a
    checkpoint written before the recipes kept that clock, or no checkpoint."""
    from liet.train.checkpoint import CHECKPOINT_DIR, RESUME_FILE, load_resume_state

    path = run_dir / CHECKPOINT_DIR / RESUME_FILE
    try:
        seconds = load_resume_state(path).get("train_seconds")
    except (FileNotFoundError, RuntimeError):
        return None
    return None if seconds is None else round(float(seconds), 1)


def _load() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def _cpu_model() -> str | None:
    """The CPU's model name (``/proc/cpuinfo``; ``None`` where there is none)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def machine() -> dict:
    """Where the runs train: host, CPU count and the CUDA device if any."""
    info = {"host": platform.node(), "cpus": os.cpu_count(), "platform": platform.platform(),
            "cpu": _cpu_model()}
    try:
        import torch

        info["cpu_capability"] = torch.backends.cpu.get_cpu_capability()  # AVX2, AVX512, ...

        if torch.cuda.is_available():
            info["gpu"] = torch.cuda.get_device_name(0)
    except Exception:  # noqa: BLE001 - a broken CUDA set-up only leaves the GPU unnamed
        pass
    return info


#: What the recipe's banner line reports, by DONE key: ``... process(es) on <device> |
#: precision <p> ...`` (the precision with ``auto`` resolved).
_REPORTED = {"device": r"process\(es\) on (\S+)", "precision": r"\| precision (\S+)"}


def _reported(run_dir: Path) -> dict[str, str | None]:
    """The device and precision the recipe last reported in ``train.log`` (``None``: not found)."""
    log = run_dir / "train.log"
    text = log.read_text(errors="replace") if log.is_file() else ""
    return {key: (re.findall(pattern, text) or [None])[-1] for key, pattern in _REPORTED.items()}


def _finish(run: Run, session: dict, iters: int, minutes: float | None,
            extra: Sequence[str], info: dict) -> dict | None:
    """Append the session record; write ``DONE`` when the run reached its budget."""
    with open(run.run_dir / "sessions.jsonl", "a") as f:
        f.write(json.dumps(session) + "\n")
    if session["exit"] != 0:
        return None
    sessions = [json.loads(line) for line in
                (run.run_dir / "sessions.jsonl").read_text().splitlines() if line.strip()]
    session_seconds = round(sum(s.get("seconds", 0.0) for s in sessions), 1)
    clock = train_seconds(run.run_dir)
    done = {
        # a session whose driver was killed left no record: the recipe's clock still has it
        "seconds": session_seconds if clock is None else clock,
        "seconds_source": "sessions" if clock is None else "checkpoint",
        "session_seconds": session_seconds,
        "steps": session["steps"],
        "iters": iters,
        "max_train_minutes": minutes or None,
        "threads": session["threads"],
        "parallel_jobs": session["parallel_jobs"],
        "load_start": sessions[0].get("load_start"),
        "load_end": session.get("load_end"),
        "sessions": len(sessions),
        **_reported(run.run_dir),
        "machine": info,
        "entry": run.entry.name,
        "mode": run.mode,
        "data_mode": run.data_mode,
        "seed": run.seed,
        "fingerprint": fingerprint(run.entry, extra),
    }
    (run.run_dir / "DONE").write_text(json.dumps(done, indent=1))
    return done


def train_runs(runs: Sequence[Run], iters: int, minutes: float | None, eval_every: int,
               extra: Sequence[str], jobs: int, data_roots: Mapping[str, Path] | None = None,
               threads: int | None = None, cwd: Path | None = None,
               poll_seconds: float = 1.0) -> list[Run]:
    """Train ``runs`` (those not finished), ``jobs`` side by side; returns the failed ones.

    Each run gets ``threads`` torch threads (default ``cpu_count // jobs``, at least 1;
    ``threads=N`` in ``extra`` wins): the quick presets' small networks are bound by
    per-operation overheads, so two one-thread runs side by side finish about twice as
    fast as two two-thread runs one after the other (benchmarks/RESULTS.md). A run's
    output goes to ``<run_dir>/train.log``. Ctrl-C (or SIGTERM) stops the running
    recipes (one SIGINT each: they finish their step and checkpoint), records their
    sessions and re-raises ``KeyboardInterrupt``; the next call resumes them.
    """
    threads = threads or max(1, (os.cpu_count() or 1) // max(1, jobs))
    for item in extra:
        if item.startswith("threads="):
            threads = int(item.split("=", 1)[1])
    info = machine()
    queue = list(runs)
    running: dict[str, tuple[subprocess.Popen, float, list | None, Run]] = {}
    failed: list[Run] = []

    def start(run: Run) -> None:
        run.run_dir.mkdir(parents=True, exist_ok=True)
        study = {"entry": dataclasses.asdict(run.entry), "mode": run.mode, "seed": run.seed,
                 "data_mode": run.data_mode, "settings": run_settings(run.entry, extra),
                 "fingerprint": fingerprint(run.entry, extra)}
        (run.run_dir / "STUDY.json").write_text(json.dumps(study, indent=1))
        done = run.run_dir / "DONE"
        if done.is_file():  # "extend": finished before, resumed to a larger budget
            done.rename(run.run_dir / "DONE.before")
        cmd = train_command(run, iters, minutes, threads, eval_every, extra, data_roots)
        print(f"[{run.key}] {' '.join(cmd[1:])}", flush=True)
        log = open(run.run_dir / "train.log", "a")
        # its own session: a Ctrl-C in the terminal reaches the driver only, which passes
        # exactly one SIGINT on (a second one would stop a recipe before it checkpoints)
        proc = subprocess.Popen(cmd, cwd=cwd, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        log.close()
        running[run.key] = (proc, time.perf_counter(), _load(), run)

    def reap(key: str, proc: subprocess.Popen, t0: float, load0: list | None, run: Run) -> None:
        seconds = time.perf_counter() - t0
        steps = last_step(run.run_dir)
        session = {"start": round(time.time() - seconds, 1), "seconds": round(seconds, 1),
                   "exit": proc.returncode, "steps": steps, "threads": threads,
                   "parallel_jobs": jobs, "load_start": load0, "load_end": _load()}
        done = _finish(run, session, iters, minutes, extra, info)
        if done is None:
            failed.append(run)
            print(f"[{key}] FAILED (exit {proc.returncode}); see {run.run_dir / 'train.log'}",
                  flush=True)
        else:
            print(f"[{key}] done: {steps} iterations in {seconds:.0f} s", flush=True)

    def on_sigterm(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        while queue or running:
            while queue and len(running) < max(1, jobs):
                start(queue.pop(0))
            time.sleep(poll_seconds)
            for key, (proc, t0, load0, run) in list(running.items()):
                if proc.poll() is not None:
                    del running[key]
                    reap(key, proc, t0, load0, run)
    except KeyboardInterrupt:
        print("[study] interrupted: stopping the running recipes (they checkpoint); rerun "
              "the same command to resume them", flush=True)
        for proc, *_ in running.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for key, (proc, t0, load0, run) in running.items():
            try:
                proc.wait(timeout=600)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            reap(key, proc, t0, load0, run)
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)
    return failed
