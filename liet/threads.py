"""OpenMP thread settings per run, decided before torch is imported (no torch import here).

libgomp, torch's OpenMP runtime, reads ``OMP_WAIT_POLICY`` once, when torch is loaded: a
script has to decide it before ``import torch``. What pays depends on the run's thread
count (measured on the project's 2-core CPU, ``benchmarks/RESULTS.md``, "Threads and the
OpenMP wait policy"):

- **one thread** (the quick presets; two such runs side by side fill the two cores):
  ``OMP_WAIT_POLICY=PASSIVE`` and ``OMP_NUM_THREADS=1``. A one-thread run has no OpenMP
  team to keep awake, so the policy costs it nothing, and no thread of it ever spins on
  a core that the run beside it needs.
- **several threads** (``threads: 0``, torch's default of one per core, or ``threads: N``
  > 1, e.g. the paper presets on 2 threads, alone on the machine): the variable is left
  unset, i.e. libgomp's default (a waiting thread spins briefly, then sleeps). Sleeping at
  once (``PASSIVE``) makes every parallel region pay a wake-up: a 2-thread USI3D fp32
  iteration took 15.8 s under ``PASSIVE`` against 10.6 s with the default, and 256 x 256
  inference 1.95 s against 1.55 s.

A value already in the environment always wins (``OMP_WAIT_POLICY=PASSIVE python ...``),
so a caller that knows better (e.g. a sweep that runs several multi-thread jobs at once)
keeps control.

Usage, first thing in a script, before anything imports torch::

    from liet.threads import configure_threads, threads_from_argv
    configure_threads(threads_from_argv(sys.argv[1:], default=0))

or, with the count already parsed (``liet eval --threads 2``): ``configure_threads(2)``.
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Mapping, MutableMapping, Sequence
from pathlib import Path

__all__ = ["PASSIVE_UP_TO", "configure_threads", "thread_environment", "threads_from_argv"]

#: Runs of at most this many threads sleep at once when waiting (``OMP_WAIT_POLICY=PASSIVE``).
PASSIVE_UP_TO = 1


def thread_environment(threads: int, environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """The variables to set for a run of ``threads`` torch threads (0: one per core).

    Returns only what is to be set: variables already in ``environ`` (default
    ``os.environ``) are never overridden.

    >>> thread_environment(1, {})
    {'OMP_WAIT_POLICY': 'PASSIVE', 'OMP_NUM_THREADS': '1'}
    >>> thread_environment(2, {})
    {'OMP_NUM_THREADS': '2'}
    >>> thread_environment(0, {})
    {}
    >>> thread_environment(1, {"OMP_WAIT_POLICY": "ACTIVE"})
    {'OMP_NUM_THREADS': '1'}
    """
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 0:
        raise ValueError(f"threads: expected an integer >= 0 (0 = one per core), got {threads!r}")
    env = os.environ if environ is None else environ
    out: dict[str, str] = {}
    if 0 < threads <= PASSIVE_UP_TO:
        out["OMP_WAIT_POLICY"] = "PASSIVE"
    if threads > 0:
        out["OMP_NUM_THREADS"] = str(threads)
    return {k: v for k, v in out.items() if k not in env}


def configure_threads(threads: int | None,
                      environ: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """Apply :func:`thread_environment` to ``environ`` (default ``os.environ``).

    Call it before torch is imported: libgomp reads the variables when it is loaded.
    Called later, it still sets them (child processes, e.g. DataLoader workers, see them)
    and warns that this process keeps the policy it started with. ``threads=None``
    (unknown) sets nothing.

    Returns:
        the variables it set.
    """
    if threads is None:
        return {}
    env = os.environ if environ is None else environ
    changes = thread_environment(threads, env)
    env.update(changes)
    if changes and environ is None and "torch" in sys.modules:
        warnings.warn("liet.threads.configure_threads: torch is already imported, so this "
                      f"process keeps its OpenMP settings ({', '.join(changes)} apply to "
                      "child processes only); call it before importing torch",
                      RuntimeWarning, stacklevel=2)
    return changes


def threads_from_argv(argv: Sequence[str], default: int | None = None,
                      key: str = "threads") -> int | None:
    """A recipe's thread count from its command line, without importing torch.

    The last ``threads=N`` override wins, else the ``threads:`` key of the ``--config``
    YAML file (``--config FILE`` or ``--config=FILE``), else ``default``. Anything that
    cannot be read gives ``default``: the recipe's own parser reports the error.

    >>> threads_from_argv(["--config", "missing.yaml", "threads=1", "iters=5"])
    1
    >>> threads_from_argv(["iters=5"], default=0)
    0
    """
    value: int | None = None
    config: str | None = None
    args = list(argv)
    for i, a in enumerate(args):
        if a == "--config" and i + 1 < len(args):
            config = args[i + 1]
        elif a.startswith("--config="):
            config = a.split("=", 1)[1]
        elif a.startswith(f"{key}="):
            try:
                value = int(a.split("=", 1)[1])
            except ValueError:
                value = None
    if value is not None:
        return value
    if config is not None:
        found = _yaml_threads(Path(config), key)
        if found is not None:
            return found
    return default


def _yaml_threads(path: Path, key: str) -> int | None:
    try:
        import yaml

        with path.open(encoding="utf-8") as f:
            data = yaml.safe_load(f)
    except (OSError, ImportError, ValueError, AttributeError):
        return None
    except Exception:  # noqa: BLE001 - any YAML error: the recipe's loader reports it
        return None
    value = data.get(key) if isinstance(data, dict) else None
    return value if isinstance(value, int) and not isinstance(value, bool) else None
