#!/usr/bin/env python
"""Where the time of a quick-preset training iteration goes (``torch.profiler``).

    python benchmarks/profile_iteration.py [--recipe usi3d iid_li liet] [--iters 5] [--warmup 3]
                                 [--threads 1] [--precision auto] [--json OUT.json]
    LIET_BENCH_SRC=/other/checkout python benchmarks/profile_iteration.py   # another tree

For each recipe it builds the iteration ``benchmarks/bench.py`` times (``GANTrainer.train_step``
with the recipe's quick preset: ``recipes/configs/<recipe>_quick.yaml``'s model, loss and
precision: dim 16, style_dim 8, mlp_dim 64, n_layer 3, dis_dim 16, crop 128, channels_last,
one thread, ``precision: auto``, i.e. bf16 where the CPU computes it natively and fp32 where
bf16 would be emulated; ``--precision`` overrides it), runs ``--warmup`` iterations, then
profiles ``--iters`` and prints, per iteration:

- **ops**: the op-level table (self CPU time of each ATen op / autograd function);
- **categories**: the same self times grouped -- convolution forward / backward, instance
  and AdaIN norms (batch-norm kernels), layer norms (group-norm kernels), padding,
  activations, dtype casts and copies (autocast), the optimiser step, other ops -- and
  the *overhead*: wall time not inside any op (Python, the objective's glue code, the
  autograd engine between ops, the profiler itself);
- **phases**: the D step's forward (objective), backward and Adam step; the same for the
  G step;
- **parts**: forward and backward time of each network part (``I.content_encoder``,
  ``R.generator``, ``D_R``, ``f_I``, ...; per-part totals over all calls). A part's
  backward is the autograd work of the ops its forward recorded (matched by the
  profiler's sequence numbers), so it is exact, not estimated. "outside parts" is the
  objective's own ops (value-range maps, losses, masks);
- **data**: the real training loader of the preset (``liet.train.data``, the embedded
  synthetic set) timed per batch, with the number of flat-crop redraws;
- **convolutions by shape** (``--shapes``): forward and backward time, calls and GFLOP/s of
  each convolution shape (input and weight), the slowest first.

The profiler slows every op a little (a few microseconds each); the unprofiled median of
the same iterations is printed beside it, and shares are of the profiled wall time.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))
# this checkout's liet (or LIET_BENCH_SRC's, to profile another tree), not an installed one
sys.path.insert(0, str(REPO))
if os.environ.get("LIET_BENCH_SRC"):
    sys.path.insert(0, os.environ["LIET_BENCH_SRC"])

QUICK_MODEL = {"dim": 16, "style_dim": 8, "mlp_dim": 64, "n_layer": 3, "dis_dim": 16}

# (category, predicate on the op name); the first match wins
CATEGORIES: list[tuple[str, tuple[str, ...]]] = [
    ("conv backward", ("convolution_backward", "ConvolutionBackward")),
    ("conv forward", ("mkldnn_convolution", "aten::convolution", "aten::_convolution",
                      "aten::conv2d", "onednn", "mkldnn_")),
    ("instance / AdaIN norm", ("batch_norm", "BatchNorm", "instance_norm")),
    ("layer norm", ("group_norm", "MunitLayerNorm", "GroupNorm")),
    ("padding", ("pad2d", "Pad2d", "aten::pad", "constant_pad", "ReflectionPad",
                 "ReplicationPad")),
    ("activations", ("relu", "threshold", "leaky_relu", "tanh", "clamp_min", "Relu",
                     "LeakyRelu", "Tanh")),
    ("casts / copies", ("aten::copy_", "aten::_to_copy", "aten::to", "ToCopy", "contiguous",
                        "aten::clone", "CloneBackward")),
    ("linear (MLPs)", ("addmm", "aten::mm", "aten::linear", "AddmmBackward", "MmBackward")),
    ("pool / resample", ("avg_pool", "upsample", "max_pool", "adaptive_avg",
                         "AvgPool", "Upsample", "MaxPool")),
    ("optimiser (fused Adam)", ("fused_adam", "_foreach", "Optimizer.step")),
]


def category(name: str) -> str:
    for cat, keys in CATEGORIES:
        if any(k in name for k in keys):
            return cat
    return "other ops"


# =============================================================================== the step
def quick_step(recipe: str, threads: int, crop: int = 128, precision: str = "auto",
               channels_last: bool = True):
    """bench.py's ``RealStep`` for the recipe's quick preset (model and loss sections);
    ``precision`` ``auto`` is resolved as the preset resolves it (``liet.runtime``)."""
    import bench
    import torch

    if threads > 0:
        torch.set_num_threads(threads)
    torch.manual_seed(0)
    step = bench.RealStep(recipe, bench._resolved_dtype(precision, "cpu"), channels_last, "cpu",
                          dict(QUICK_MODEL), loss_overrides=bench.quick_loss_overrides(recipe))
    batch = step.prepare(bench.synthetic_batch(crop))
    return step, batch


@contextlib.contextmanager
def labelled(step):
    """Profiler scopes for the network parts and for the phases of ``train_step``."""
    import bench
    import torch
    from torch.autograd.profiler import record_function

    tr = step.trainer
    handles, saved = [], []
    for name, mod in bench._parts(step.model).items():
        def pre(_m, _i, name=name):
            rf = record_function(f"part::{name}")
            rf.__enter__()
            _m._liet_rf = getattr(_m, "_liet_rf", []) + [rf]

        def post(_m, _i, _o):
            _m._liet_rf.pop().__exit__(None, None, None)

        handles.append(mod.register_forward_pre_hook(pre))
        handles.append(mod.register_forward_hook(post))
    phase = {"now": "d"}

    def wrap(obj, attr, label_fn):
        orig = getattr(obj, attr)

        def inner(*a, **k):
            label = label_fn()
            with record_function(f"phase::{label}"):
                return orig(*a, **k)
        saved.append((obj, attr, orig))
        setattr(obj, attr, inner)

    def set_phase(p):
        def f():
            phase["now"] = p
            return f"{p} forward"
        return f

    wrap(tr.objective, "discriminator_loss", set_phase("d"))
    wrap(tr.objective, "generator_loss", set_phase("g"))
    wrap(tr.opt_d, "step", lambda: "d optimiser")
    wrap(tr.opt_g, "step", lambda: "g optimiser")
    orig_backward = torch.Tensor.backward

    def backward(self, *a, **k):
        with record_function(f"phase::{phase['now']} backward"):
            return orig_backward(self, *a, **k)

    torch.Tensor.backward = backward
    try:
        yield
    finally:
        torch.Tensor.backward = orig_backward
        for obj, attr, orig in saved:
            if attr in vars(obj):
                delattr(obj, attr)
            else:  # pragma: no cover
                setattr(obj, attr, orig)
        for h in handles:
            h.remove()


# =============================================================================== analysis
def analyse(events, n_iters: int, wall_s: float) -> dict:
    """Per-iteration tables from the profiler's events (see the module docstring)."""
    ops, cats = defaultdict(lambda: [0.0, 0]), defaultdict(float)
    phases, part_fwd = defaultdict(float), defaultdict(float)
    scopes = []  # (start, end, part name)
    seq_part: dict[tuple[int, int], str] = {}
    total_self = 0.0
    evs = list(events)
    for e in evs:
        if e.name.startswith("part::"):
            scopes.append((e.time_range.start, e.time_range.end, e.name[6:]))
            part_fwd[e.name[6:]] += e.cpu_time_total
    for e in evs:
        if e.name.startswith("phase::"):
            phases[e.name[7:]] += e.cpu_time_total
            continue
        if e.name.startswith(("part::", "ProfilerStep", "iteration")):
            continue
        ops[e.name][0] += e.self_cpu_time_total
        ops[e.name][1] += 1
        total_self += e.self_cpu_time_total
        opt = "Optimizer.step" in e.name
        cats["optimiser (fused Adam)" if opt else category(e.name)] += e.self_cpu_time_total
    # forward ops inside a part scope -> their sequence numbers -> that part's backward
    scopes.sort()
    import bisect

    starts = [s[0] for s in scopes]
    for e in evs:
        seq = getattr(e, "sequence_nr", -1)
        if seq is None or seq < 0 or e.name.startswith(("part::", "phase::", "autograd::")):
            continue
        i = bisect.bisect_right(starts, e.time_range.start) - 1
        while i >= 0 and scopes[i][1] < e.time_range.start:
            i -= 1
        if i >= 0 and scopes[i][0] <= e.time_range.start <= scopes[i][1]:
            seq_part.setdefault((e.thread, seq), scopes[i][2])
    part_bwd = defaultdict(float)
    for e in evs:
        if e.name.startswith("autograd::engine::evaluate_function"):
            key = (getattr(e, "fwd_thread", 0), getattr(e, "sequence_nr", -1))
            part_bwd[seq_part.get(key, "outside parts")] += e.cpu_time_total
    us = 1e-6 / n_iters
    wall = wall_s / n_iters
    overhead = max(0.0, wall - total_self * us)
    out = {
        "wall_s_per_iter": wall,
        "ops": sorted(((k, v[0] * us, v[1] / n_iters) for k, v in ops.items()),
                      key=lambda r: -r[1]),
        "categories": sorted(((k, v * us) for k, v in cats.items()), key=lambda r: -r[1])
        + [("overhead (outside ops: Python, autograd engine, profiler)", overhead)],
        "phases": [(k, phases[k] * us) for k in ("d forward", "d backward", "d optimiser",
                                                  "g forward", "g backward", "g optimiser")
                   if k in phases],
    }
    fwd_sum = sum(part_fwd.values())
    phase_fwd = sum(phases.get(k, 0.0) for k in ("d forward", "g forward"))
    parts = [(p, part_fwd.get(p, 0.0) * us, part_bwd.get(p, 0.0) * us)
             for p in sorted(set(part_fwd) | set(part_bwd) - {"outside parts"})]
    parts.sort(key=lambda r: -(r[1] + r[2]))
    parts.append(("outside parts", max(0.0, phase_fwd - fwd_sum) * us,
                  part_bwd.get("outside parts", 0.0) * us))
    out["parts"] = parts
    return out


def profile_data(recipe: str, n: int = 40) -> dict:
    """The preset's real loader (num_workers 0), timed per batch, with redraw counts."""
    import torch

    from liet.train.config import DataConfig
    from liet.train.data import build_train_loader
    from liet.train.distributed import DistEnv

    cfg = DataConfig(crop=128)
    loader, _, samples = build_train_loader(cfg, DistEnv(device=torch.device("cpu")), 0, 0,
                                            n + 5)
    crops = {"n": 0}
    orig = samples._crop

    def counted(*a, **k):
        crops["n"] += 1
        return orig(*a, **k)

    samples._crop = counted
    it = iter(loader)
    for _ in range(5):
        next(it)
    crops["n"] = 0
    times = []
    for _ in range(n):
        t = time.perf_counter()
        next(it)
        times.append(time.perf_counter() - t)
    return {"batch_median_s": statistics.median(times), "batch_mean_s": statistics.mean(times),
            "crops_per_batch": crops["n"] / n, "redraws_per_batch": crops["n"] / n - 3}


def run(recipe: str, a: argparse.Namespace) -> dict:
    import torch
    from torch.profiler import ProfilerActivity, profile

    step, batch = quick_step(recipe, a.threads, precision=a.precision)
    for _ in range(a.warmup):
        step(batch)
    plain = []
    for _ in range(a.iters):
        t = time.perf_counter()
        step(batch)
        plain.append(time.perf_counter() - t)
    with labelled(step), profile(activities=[ProfilerActivity.CPU],
                                 record_shapes=a.shapes) as prof:
        t = time.perf_counter()
        for _ in range(a.iters):
            step(batch)
        wall = time.perf_counter() - t
    res = analyse(prof.events(), a.iters, wall)
    if a.shapes:
        res["conv_shapes"] = conv_shapes(prof.events(), a.iters)
    res["unprofiled_median_s"] = statistics.median(plain)
    res["recipe"], res["threads"] = recipe, torch.get_num_threads()
    res["precision"] = step.trainer.precision  # auto resolved
    if not a.no_data:
        res["data"] = profile_data(recipe)
    return res


def conv_shapes(events, n_iters: int) -> list[dict]:
    """Per convolution shape (input, weight; batch included), per iteration: forward and
    backward self time (s), calls, and the GFLOP/s of each (forward: 2 x multiply-adds of
    the output; backward: that for each gradient it computes, of the input and of the
    weight), slowest first."""
    import math

    rows: dict[tuple[tuple, tuple], dict] = {}
    for e in events:
        name = e.name
        if name not in ("aten::convolution_backward", "aten::mkldnn_convolution",
                        "aten::_slow_conv2d_forward", "aten::_slow_conv2d_backward"):
            continue
        shapes = e.input_shapes
        backward = name.endswith("backward")
        # backward: (grad_output, input, weight, ...); forward: (input, weight, ...)
        out, x, w = (shapes[0], shapes[1], shapes[2]) if backward else (None, shapes[0], shapes[1])
        if len(x) != 4 or len(w) != 4:
            continue
        r = rows.setdefault((tuple(x), tuple(w)), {
            "input": list(x), "weight": list(w), "forward_s": 0.0, "backward_s": 0.0,
            "calls": 0, "gflop_forward": None})
        r["backward_s" if backward else "forward_s"] += e.self_cpu_time_total / 1e6 / n_iters
        if name == "aten::convolution_backward":  # the FLOPs once: _slow_conv2d_backward
            r["gflop_forward"] = 2 * math.prod(out) * w[1] * w[2] * w[3] / 1e9  # runs inside it
            mask = (getattr(e, "concrete_inputs", None) or [None])[-1]
            grads = sum(map(bool, mask[:2])) if isinstance(mask, list) and len(mask) >= 2 else 2
            r["backward_gflop"] = r.get("backward_gflop", 0.0) + grads * r["gflop_forward"]
        elif not backward:
            r["calls"] += 1
    out_rows = []
    for r in rows.values():
        r["calls"] = round(r["calls"] / n_iters)
        g = r.pop("gflop_forward")
        gb = r.pop("backward_gflop", 0.0) / n_iters  # summed over the backward calls
        r["forward_gflops"] = (g / (r["forward_s"] / max(r["calls"], 1))
                               if g and r["forward_s"] else None)
        r["backward_gflops"] = gb / r["backward_s"] if gb and r["backward_s"] else None
        out_rows.append(r)
    return sorted(out_rows, key=lambda r: -(r["forward_s"] + r["backward_s"]))


# =============================================================================== output
def markdown(res: dict, top: int) -> str:
    w = res["wall_s_per_iter"]

    def ms(v):
        return f"{1e3 * v:.1f}"

    def pct(v):
        return f"{100 * v / w:.1f} %"

    out = [f"### {res['recipe']}: {ms(w)} ms per profiled iteration "
           f"(unprofiled median {ms(res['unprofiled_median_s'])} ms), {res['threads']} thread(s), "
           f"{res.get('precision', 'bf16')}",
           "", "| category | ms / it | share |", "|---|---|---|"]
    out += [f"| {k} | {ms(v)} | {pct(v)} |" for k, v in res["categories"]]
    out += ["", "| phase | ms / it | share |", "|---|---|---|"]
    out += [f"| {k} | {ms(v)} | {pct(v)} |" for k, v in res["phases"]]
    out += ["", "| part | forward ms / it | backward ms / it | share |", "|---|---|---|---|"]
    out += [f"| {p} | {ms(f)} | {ms(b)} | {pct(f + b)} |" for p, f, b in res["parts"]]
    out += ["", f"| op (top {top} by self time) | ms / it | calls / it | share |",
            "|---|---|---|---|"]
    out += [f"| `{k}` | {ms(v)} | {n:.0f} | {pct(v)} |" for k, v, n in res["ops"][:top]]
    if res.get("conv_shapes"):
        def rate(v):
            return "-" if v is None else f"{v:.0f}"

        out += ["", "| convolution (input, weight) | calls / it | forward ms / it | backward ms / it "
                    "| forward GFLOP/s | backward GFLOP/s |", "|---|---|---|---|---|---|"]
        out += [f"| {r['input']} * {r['weight']} | {r['calls']} | {ms(r['forward_s'])} | "
                f"{ms(r['backward_s'])} | {rate(r['forward_gflops'])} | {rate(r['backward_gflops'])} |"
                for r in res["conv_shapes"][:top]]
    if "data" in res:
        d = res["data"]
        out += ["", f"Data (the real loader, num_workers 0): {ms(d['batch_median_s'])} ms per "
                    f"batch (median; mean {ms(d['batch_mean_s'])}), "
                    f"{d['redraws_per_batch']:.2f} flat-crop redraws per batch."]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--recipe", nargs="+", default=["usi3d", "iid_li", "liet"],
                   choices=("usi3d", "iid_li", "liet"))
    p.add_argument("--iters", type=int, default=5)
    p.add_argument("--warmup", type=int, default=3)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--precision", choices=("auto", "fp32", "bf16"), default="auto",
                   help="autocast precision; auto (the quick presets'): bf16 where the CPU "
                        "computes it natively, else fp32")
    p.add_argument("--top", type=int, default=25, help="rows of the op table")
    p.add_argument("--no-data", action="store_true", help="skip the data-loader timing")
    p.add_argument("--shapes", action="store_true",
                   help="also a table of the convolutions by shape (records shapes: slower)")
    p.add_argument("--json", type=Path, default=None, help="also write the results here")
    a = p.parse_args(argv)
    results = []
    for recipe in a.recipe:
        load0 = os.getloadavg()[0]
        r = run(recipe, a)
        r["load_before_after"] = [load0, os.getloadavg()[0]]
        results.append(r)
        print(markdown(r, a.top))
        print(f"\n(load average before / after: {load0:.2f} / {os.getloadavg()[0]:.2f})\n",
              flush=True)
    if a.json:
        a.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
