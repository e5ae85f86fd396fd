"""The Makefile's runs preload a caching malloc only where one is given or found."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _dry_run(target: str, *variables: str) -> str:
    """The last command ``make -n target`` would run (the set-up stamp taken as made)."""
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    out = subprocess.run(["make", "-n", "--no-print-directory", "-o", ".venv/.installed", target,
                          *variables], cwd=ROOT, env=env, capture_output=True, text=True,
                         check=True).stdout
    return out.strip().splitlines()[-1]


@pytest.mark.parametrize("target, script", [("demo", "recipes/liet.py"),
                                            ("reproduce", "benchmarks/reproduce.py")])
def test_runs_preload_the_given_malloc(target, script):
    lib = "/opt/lib/libtcmalloc_minimal.so.4"
    assert _dry_run(target, f"MALLOC={lib}").startswith(f"LD_PRELOAD={lib} .venv/bin/python {script}")
    assert _dry_run(target, "MALLOC=").startswith(f".venv/bin/python {script}")
