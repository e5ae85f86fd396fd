#!/usr/bin/env python
"""The machine's own ceiling: how many GFLOP/s its CPU reaches on the kernels training uses.

    python benchmarks/peak_flops.py [--dtype fp32] [--size 2048] [--json OUT.json]

A training iteration's GFLOP/s (``benchmarks/bench.py``) means little alone: 53 GFLOP/s is
near the top on one CPU and a quarter of it on another. This script measures, on an
otherwise idle machine:

- **matmul**: a square ``size`` x ``size`` matrix product (the best a CPU core does with
  torch's BLAS), on one thread, on every core (``torch.get_num_threads()`` at start), and
  as two one-thread processes at once (do two runs side by side share the cores' compute?);
- **conv forward**: the quick presets' convolution shapes (``CONV_SHAPES``: batch 1,
  channels_last, ``dtype``), forward only, one thread and every core.

Each figure is the best of 4 rounds (GFLOP counted as 2 x multiply-adds; three significant
digits). Prints one JSON object; ``--json`` also writes it. Example (the 2-core AMD EPYC,
AVX2, fp32, idle): ``{"matmul": {"1 thread": 83.7, "2 threads": 156.0, "two 1-thread processes":
[79.5, 78.3]}, ...}``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

#: (in channels, out channels, kernel, input height = width): the quick presets' largest
#: convolutions (res blocks 64 -> 64 at 32 x 32; the decoders' 5 x 5 after upsampling; an
#: encoder's 4 x 4, here at stride 1; the 7 x 7 input layer).
CONV_SHAPES = ((64, 64, 3, 32), (64, 32, 5, 64), (32, 16, 5, 128), (16, 32, 4, 128),
               (3, 16, 7, 128))

DTYPES = {"fp32": "float32", "bf16": "bfloat16"}


def _best_seconds(fn, repeats: int, rounds: int = 4) -> float:
    fn()
    fn()
    best = float("inf")
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(repeats):
            fn()
        best = min(best, (time.perf_counter() - t) / repeats)
    return best


def matmul_gflops(size: int, dtype: str, threads: int, repeats: int = 8) -> float:
    import torch

    torch.set_num_threads(threads)
    dt = getattr(torch, DTYPES[dtype])
    a, b = torch.randn(size, size, dtype=dt), torch.randn(size, size, dtype=dt)
    return 2 * size**3 / _best_seconds(lambda: a @ b, repeats) / 1e9


def conv_gflops(c_in: int, c_out: int, k: int, hw: int, dtype: str, threads: int,
                repeats: int = 20) -> float:
    """Forward GFLOP/s of a ``k`` x ``k`` convolution (padding ``k // 2``, channels_last)."""
    import torch

    torch.set_num_threads(threads)
    dt = getattr(torch, DTYPES[dtype])
    x = torch.randn(1, c_in, hw, hw, dtype=dt).to(memory_format=torch.channels_last)
    conv = torch.nn.Conv2d(c_in, c_out, k, padding=k // 2).to(dt, memory_format=torch.channels_last)
    with torch.no_grad():
        out = conv(x)
        flop = 2 * c_in * c_out * k * k * out.shape[-2] * out.shape[-1]
        return flop / _best_seconds(lambda: conv(x), repeats) / 1e9


def measure(size: int, dtype: str, pair: bool = True) -> dict:
    """Every figure of the module docstring; torch's thread count is restored after."""
    import torch

    cores = torch.get_num_threads()
    try:
        return _measure(size, dtype, pair, cores)
    finally:
        torch.set_num_threads(cores)


def _figure(gflops: float) -> float:
    """A rate to three significant digits: a loaded core's tiny rate is not reported as 0."""
    return float(f"{gflops:.3g}")


def _measure(size: int, dtype: str, pair: bool, cores: int) -> dict:
    counts = [1] if cores == 1 else [1, cores]

    def label(n: int) -> str:
        return f"{n} thread{'s' if n > 1 else ''}"

    res: dict = {"dtype": dtype, "size": size, "cores": cores, "load_before": os.getloadavg()[0]}
    res["matmul"] = {label(n): _figure(matmul_gflops(size, dtype, n)) for n in counts}
    if pair:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--dtype", dtype, "--size",
               str(size), "--matmul-one-thread"]
        procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True) for _ in range(2)]
        res["matmul"]["two 1-thread processes"] = [_figure(float(p.communicate()[0]))
                                                   for p in procs]
    res["conv forward"] = {
        f"{ci}->{co} {k}x{k} @{hw}": {label(n): _figure(conv_gflops(ci, co, k, hw, dtype, n))
                                      for n in counts}
        for ci, co, k, hw in CONV_SHAPES}
    res["load_after"] = os.getloadavg()[0]
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--dtype", choices=sorted(DTYPES), default="fp32")
    p.add_argument("--size", type=int, default=2048, help="matmul size (default 2048)")
    p.add_argument("--no-pair", action="store_true",
                   help="skip the two one-thread processes side by side")
    p.add_argument("--json", type=Path, default=None, help="also write the results here")
    p.add_argument("--matmul-one-thread", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.size < 1:
        p.error(f"--size: expected a positive integer, got {a.size}")
    if a.matmul_one_thread:  # the worker of the side-by-side pair
        print(matmul_gflops(a.size, a.dtype, 1))
        return 0
    res = measure(a.size, a.dtype, pair=not a.no_pair)
    text = json.dumps(res, indent=1)
    print(text)
    if a.json:
        a.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
