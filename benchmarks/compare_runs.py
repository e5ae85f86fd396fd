#!/usr/bin/env python
"""Compare the loss curves of two training runs (e.g. bf16 against fp32).

    python benchmarks/compare_runs.py RUN_A RUN_B [--window 50] [--terms g/total d/total ...]

RUN_A, RUN_B: run directories (or their ``log.jsonl``) written by ``recipes/*.py``. For each
logged loss term, both runs' values are averaged over windows of ``--window`` iterations;
the table shows those means, their relative difference and, over the whole run, the
Pearson correlation of the two windowed curves and of their per-window changes. Runs with
the same seed see the same data and noise, so a stable low-precision run tracks the fp32
curve window by window; a diverging or NaN run shows as a growing difference.

How to make the two runs (the quick preset, a few hundred iterations)::

    python recipes/usi3d.py --config recipes/configs/usi3d_quick.yaml run_dir=/tmp/fp32
    python recipes/usi3d.py --config recipes/configs/usi3d_quick.yaml precision=bf16 \\
        channels_last=true run_dir=/tmp/bf16
    python benchmarks/compare_runs.py /tmp/fp32 /tmp/bf16
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path


def read_log(path: Path) -> list[dict]:
    path = path / "log.jsonl" if path.is_dir() else path
    rows = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if line:
            rec = json.loads(line)
            if "step" in rec:
                rows.append(rec)
    return rows


def windows(rows: list[dict], term: str, size: int) -> list[tuple[int, float]]:
    out: dict[int, list[float]] = {}
    for r in rows:
        v = r.get(term)
        if isinstance(v, (int, float)):
            out.setdefault((int(r["step"]) - 1) // size, []).append(float(v))
    return [(k, sum(v) / len(v)) for k, v in sorted(out.items())]


def pearson(a: list[float], b: list[float]) -> float:
    n = len(a)
    if n < 3:
        return float("nan")
    ma, mb = sum(a) / n, sum(b) / n
    sa = math.sqrt(sum((x - ma) ** 2 for x in a))
    sb = math.sqrt(sum((y - mb) ** 2 for y in b))
    if sa == 0 or sb == 0:
        return float("nan")
    return sum((x - ma) * (y - mb) for x, y in zip(a, b)) / (sa * sb)


def compare(a_rows, b_rows, terms, size):
    report = {}
    for term in terms:
        wa, wb = dict(windows(a_rows, term, size)), dict(windows(b_rows, term, size))
        keys = sorted(set(wa) & set(wb))
        if not keys:
            continue
        va, vb = [wa[k] for k in keys], [wb[k] for k in keys]
        rel = [abs(x - y) / max(abs(x), 1e-12) for x, y in zip(va, vb)]
        da = [y - x for x, y in zip(va, va[1:])]
        db = [y - x for x, y in zip(vb, vb[1:])]
        finite = all(math.isfinite(v) for v in va + vb)
        report[term] = {"windows": [(k * size + 1, (k + 1) * size) for k in keys], "a": va,
                        "b": vb, "rel_diff": rel, "corr": pearson(va, vb),
                        "corr_changes": pearson(da, db), "finite": finite,
                        "first_to_last_a": va[-1] / va[0] if va[0] else float("nan"),
                        "first_to_last_b": vb[-1] / vb[0] if vb[0] else float("nan")}
    return report


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_a", type=Path)
    p.add_argument("run_b", type=Path)
    p.add_argument("--window", type=int, default=50)
    p.add_argument("--terms", nargs="*", default=None,
                   help="loss terms (default: every g/* and d/* term but lr and time)")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    ra, rb = read_log(a.run_a), read_log(a.run_b)
    terms = a.terms or sorted({k for r in ra for k in r
                               if k.startswith(("g/", "d/"))})
    rep = compare(ra, rb, terms, a.window)
    if a.json:
        print(json.dumps(rep, indent=1))
        return 0
    print(f"A = {a.run_a}  ({len(ra)} log records, last step {ra[-1]['step'] if ra else '-'})")
    print(f"B = {a.run_b}  ({len(rb)} log records, last step {rb[-1]['step'] if rb else '-'})")
    for term, r in rep.items():
        print(f"\n{term}: corr {r['corr']:.3f}, corr of changes {r['corr_changes']:.3f}, "
              f"last/first A {r['first_to_last_a']:.3f} B {r['first_to_last_b']:.3f}, "
              f"max rel diff {max(r['rel_diff']):.3f}, finite {r['finite']}")
        print("  iterations        A            B        rel diff")
        for (s0, s1), x, y, d in zip(r["windows"], r["a"], r["b"], r["rel_diff"]):
            print(f"  {s0:5d}-{s1:<5d} {x:12.5g} {y:12.5g}    {d:7.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
