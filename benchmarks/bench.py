#!/usr/bin/env python
"""Training and inference benchmark of the zoo's GANs.

    python benchmarks/bench.py [--recipe METHOD] [--crop 128] [--dtype fp32|bf16]
                               [--channels-last] [--device cpu|cuda] [--iters N] [--json]

What it measures, each configuration in a fresh subprocess (so the peak memory is that
configuration's own):

- **train**: full training iterations, ``GANTrainer.train_step`` of ``liet.train`` with the
  method's real objective (``liet.train.methods``: default loss config plus the method's
  ``benchmark_loss``) and its Adam
  optimisers: one discriminator step and one generator step per iteration. Data loading is
  excluded: the batch is synthetic random tensors of the right shapes and ranges (image,
  sparse LiDAR intensity and its mask, albedo and shade domain samples, all [0, 1]).
  Warm-up iterations first, then ``--iters`` timed ones: median, min, max, IQR, process CPU
  time. FLOPs of one iteration are counted with ``torch.utils.flop_counter.FlopCounterMode``
  (convolutions and matrix products only, as the reference was counted), per network part
  and step with ``--flops-detail``. LIET's perceptual loss uses a randomly initialised timm
  VGG-19 (``loss.vgg_pretrained=false``; no weights can be downloaded here) and its FLOPs
  **are included** (they are convolutions of the iteration).
- **infer**: ``model.decompose`` (image -> albedo, shade; IID-LI also takes the LiDAR map)
  at 256 x 256 and 500 x 600 (H x W), in eval mode under ``torch.inference_mode``; bf16 is
  ``torch.autocast`` as in ``liet.inference``.
- **peak RSS** (``resource.getrusage(RUSAGE_SELF).ru_maxrss`` of the worker process;
  psutil is used for the current RSS if installed) and **achieved GFLOP/s** = counted
  FLOPs / median time.

The default OpenMP wait policy is ``PASSIVE`` (as in ``recipes/*.py``): on a CPU shared with
other work, spinning OpenMP threads make iterations up to 10x slower. The load average
before and after each run is recorded, since other processes on the machine slow it down.

``LIET_BENCH_SRC=/other/checkout`` benchmarks another source tree with this script (for
A/B comparisons). ``--sweep`` runs the matrix recorded in RESULTS.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent

INFER_SIZES = ((256, 256), (500, 600))


# =============================================================================== worker side
def _peak_rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2  # KiB -> GiB


def _current_rss_gb() -> float | None:
    try:
        import psutil  # type: ignore[import-not-found]
    except ImportError:
        try:
            with open("/proc/self/statm") as f:
                return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1024**3
        except OSError:
            return None
    return psutil.Process().memory_info().rss / 1024**3


def _cpu_busy_s() -> float | None:
    """Busy CPU seconds of the whole machine so far (all CPUs, from /proc/stat)."""
    try:
        with open("/proc/stat") as f:
            fields = [int(v) for v in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)  # idle + iowait
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def _own_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


class OtherLoad:
    """CPU time that *other* processes used while the block ran, as a share of the machine
    (0: this benchmark had the machine to itself; 0.5: others used one of two cores)."""

    def __enter__(self):
        self.t, self.busy, self.own = time.perf_counter(), _cpu_busy_s(), _own_cpu_s()
        return self

    def __exit__(self, *exc) -> None:
        busy = _cpu_busy_s()
        wall = time.perf_counter() - self.t
        if busy is None or self.busy is None or wall <= 0:
            self.share = None
            return
        others = max(0.0, (busy - self.busy) - (_own_cpu_s() - self.own))
        self.share = round(others / (wall * (os.cpu_count() or 1)), 3)


def machine_busy_share(seconds: float = 2.0) -> float | None:
    """Share of all CPUs busy over the next ``seconds`` (this process sleeps meanwhile)."""
    b0, t0 = _cpu_busy_s(), time.perf_counter()
    time.sleep(seconds)
    b1 = _cpu_busy_s()
    if b0 is None or b1 is None:
        return None
    return (b1 - b0) / ((time.perf_counter() - t0) * (os.cpu_count() or 1))


def _stats(times: list[float]) -> dict[str, float]:
    t = sorted(times)
    q = statistics.quantiles(t, n=4) if len(t) >= 2 else [t[0], t[0], t[0]]
    return {"median_s": statistics.median(t), "min_s": t[0], "max_s": t[-1],
            "iqr_s": q[2] - q[0], "n": len(t), "times_s": [round(x, 4) for x in times]}


def synthetic_batch(crop: int, batch_size: int = 1, seed: int = 0, lidar_density: float = 0.3):
    """Random training batch of the right shapes and ranges (all in [0, 1])."""
    import torch

    g = torch.Generator().manual_seed(seed)
    shape = (batch_size, 1, crop, crop)
    mask = (torch.rand(shape, generator=g) < lidar_density).float()
    return {
        "image": torch.rand(batch_size, 3, crop, crop, generator=g),
        "lidar": torch.rand(shape, generator=g) * mask,
        "mask": mask,
        "domain_albedo": torch.rand(batch_size, 3, crop, crop, generator=g),
        "domain_shade": torch.rand(batch_size, 3, crop, crop, generator=g),
    }


def _has_method_registry() -> bool:
    """Whether the benchmarked tree has ``liet.train.methods`` (an older tree given with
    ``LIET_BENCH_SRC`` may predate it)."""
    import importlib.util

    return importlib.util.find_spec("liet.train.methods") is not None


def _objective_factory(recipe: str):
    """``(objective class, loss config)`` of a method, as benchmarked (LIET: no pretrained
    VGG, which cannot be loaded here)."""
    if _has_method_registry():
        from liet.train.methods import get_method

        method = get_method(recipe)
        return method.objective, method.loss(**method.benchmark_loss)
    from liet.train import objectives as O  # an older tree

    make, cfg = {"usi3d": (O.USI3DObjective, O.USI3DLossConfig),
                 "iid_li": (O.IIDLIObjective, O.IIDLILossConfig),
                 "liet": (O.LIETObjective, O.LIETLossConfig)}[recipe]
    return make, cfg(vgg_pretrained=False) if recipe == "liet" else cfg()


def quick_loss_overrides(recipe: str) -> dict:
    """The ``loss`` section of ``recipes/configs/<recipe>_quick.yaml`` (e.g. LIET's quick
    preset has ``vgg: 0``), read with the project's YAML loader."""
    from liet.train.config import load_yaml

    try:
        from liet.train.methods import get_method
        path = get_method(recipe).preset_path("quick")
    except ImportError:  # a benchmarked tree older than the method registry
        path = REPO / "recipes" / "configs" / f"{recipe}_quick.yaml"
    return dict(load_yaml(path).get("loss") or {})


def _replace_known(cfg, overrides: dict):
    """``dataclasses.replace(cfg, **overrides)`` for the keys ``cfg`` has (a benchmarked
    older tree may lack newer keys: they are skipped with a notice)."""
    import dataclasses

    names = {f.name for f in dataclasses.fields(cfg)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        print(f"[bench] {type(cfg).__name__} of this tree has no {', '.join(unknown)}: skipped",
              file=sys.stderr)
    kw = {k: v for k, v in overrides.items() if k in names and k != "vgg_pretrained"}
    return dataclasses.replace(cfg, **kw)


class RealStep:
    """``GANTrainer.train_step`` of liet.train, set up like ``GANTrainer.setup`` minus data,
    run directory and logging (model, objective, Adam, StepLR on the device)."""

    def __init__(self, recipe: str, precision: str, channels_last: bool, device: str,
                 model_overrides: dict, unfused_adam: bool = False,
                 loss_overrides: dict | None = None, compile: bool = False) -> None:
        import dataclasses

        import torch

        from liet.train import GANTrainer
        from liet.train.config import OptimConfig
        from liet.train.distributed import DistEnv

        make_objective, loss_cfg = _objective_factory(recipe)
        if loss_overrides:
            loss_cfg = _replace_known(loss_cfg, loss_overrides)
        optim = dataclasses.replace(OptimConfig(), fused=not unfused_adam)
        dev = torch.device(device)
        if _has_method_registry():
            from liet.models import model_config
            from liet.train import get_method

            method = get_method(recipe)
            cfg = method.config_class(
                precision=precision, channels_last=channels_last, device=device, progress=False,
                model=model_config(method.model, model_overrides), loss=loss_cfg, optim=optim)
            tr = GANTrainer(cfg, method)
            tr.env = DistEnv(device=dev)
            tr.build_networks()  # model, objective, parameter lists, Adam + StepLR, as setup()
            extra = "".join(f", {k}={v}" for k, v in method.benchmark_loss.items())
        else:  # an older tree (LIET_BENCH_SRC before the method registry)
            import liet
            from liet.models.config import ModelConfig
            from liet.train import TrainConfig

            known = {f.name for f in dataclasses.fields(ModelConfig)}
            skipped = sorted(set(model_overrides) - known)
            if skipped:  # newer keys (the preset's part names, at their defaults there)
                print(f"[bench] this tree's ModelConfig has no {', '.join(skipped)}: skipped",
                      file=sys.stderr)
            cfg = TrainConfig(precision=precision, channels_last=channels_last, device=device,
                              model={k: v for k, v in model_overrides.items() if k in known},
                              progress=False, optim=optim)
            cfg.loss = loss_cfg  # type: ignore[attr-defined]
            tr = GANTrainer(cfg, recipe=recipe, model_name=recipe, make_objective=make_objective)
            tr.env = DistEnv(device=dev)
            model = liet.create_model(recipe, **cfg.model).to(dev)
            if channels_last:
                model.to(memory_format=torch.channels_last)
            tr.model, tr.objective = model, make_objective(loss_cfg).to(dev)
            tr.g_params = [p for p in model.generator_parameters() if p.requires_grad]
            tr.d_params = [p for p in model.discriminator_parameters() if p.requires_grad]
            tr.build_optimizers(optim, dev)
            extra = ", vgg_pretrained=False" if recipe == "liet" else ""
        if compile:  # the trainer's hook (cfg.compile), where the benchmarked tree has one
            cfg.compile = True  # type: ignore[attr-defined]
            if not hasattr(tr, "compile_networks"):
                raise SystemExit("--compile: this liet tree has no GANTrainer.compile_networks")
            tr.compile_networks()
        self.trainer, self.model, self.device, self.channels_last = tr, tr.model, dev, channels_last
        self.description = (f"liet.train.GANTrainer.train_step + {make_objective.__name__}"
                            f"({type(loss_cfg).__name__} "
                            f"{'of the quick preset' if loss_overrides else 'defaults'}{extra})")
        if unfused_adam:
            self.description += " [what-if: optim.fused=false, the per-tensor Adam loop]"

    def prepare(self, batch):
        import torch

        out = {}
        for k, v in batch.items():
            v = v.to(self.device)
            if self.channels_last and v.ndim == 4:
                v = v.contiguous(memory_format=torch.channels_last)
            out[k] = v
        return out

    def __call__(self, batch) -> dict:
        return self.trainer.train_step(batch)


def _parts(model) -> dict[str, object]:
    """The model's networks by a short name: ``I.content_encoder``, ``D_R``, ``f_I``, ..."""
    parts = {}
    for d, dom in model.domains.items():
        for k in ("content_encoder", "style_encoder", "generator"):
            parts[f"{d}.{k}"] = getattr(dom, k)
    for d, m in model.discriminators.items():
        parts[f"D_{d}"] = m
    for d, m in model.mappings.items():
        parts[f"f_{d}"] = m
    for k in ("merger", "densifier"):
        if getattr(model, k, None) is not None:
            parts[k] = getattr(model, k)
    return parts


class _CallCounter:
    """Counts forward calls of each part (a context manager)."""

    def __init__(self, model) -> None:
        self.parts = _parts(model)
        self.calls: dict[str, int] = {}

    def __enter__(self):
        self.handles = []
        for name, mod in self.parts.items():
            def hook(_m, _i, name=name):
                self.calls[name] = self.calls.get(name, 0) + 1
            self.handles.append(mod.register_forward_pre_hook(hook))
        return self

    def __exit__(self, *exc) -> None:
        for h in self.handles:
            h.remove()


def _flops_detail(tr, batch) -> dict:
    """Exact FLOPs of the D and the G step and which networks each step runs how often.

    The totals come from one real iteration (forward and backward, as timed). The per-call
    forward cost of each network comes from a forward-only pass (FlopCounterMode's
    attribution of backward FLOPs to modules is unreliable for networks called through
    model methods, so none is attempted).
    """
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    obj, model = tr.objective, tr.model
    out: dict = {}
    with FlopCounterMode(display=False) as fc, _CallCounter(model) as cc:
        with tr._autocast():
            d_total, _ = obj.discriminator_loss(model, batch)
        d_total.backward()
    out["d_step_gflop"], out["d_step_calls"] = fc.get_total_flops() / 1e9, dict(sorted(cc.calls.items()))
    for p in tr.d_params:
        p.requires_grad_(False)
    try:
        with FlopCounterMode(display=False) as fc, _CallCounter(model) as cc:
            with tr._autocast():
                g_total, _ = obj.generator_loss(model, batch)
            g_total.backward()
    finally:
        for p in tr.d_params:
            p.requires_grad_(True)
    out["g_step_gflop"], out["g_step_calls"] = fc.get_total_flops() / 1e9, dict(sorted(cc.calls.items()))
    tr.opt_g.zero_grad(set_to_none=True)
    tr.opt_d.zero_grad(set_to_none=True)
    # forward cost of one call of each network, from a no-grad pass of both steps
    fwd = FlopCounterMode(display=False, depth=None)
    with torch.no_grad(), fwd, _CallCounter(model) as cc, tr._autocast():
        obj.discriminator_terms(model, batch)
        obj.generator_terms(model, batch)
    counts = fwd.get_flop_counts()
    per_call = {}
    for name, mod in _parts(model).items():
        cls = type(mod).__name__
        # a part called on its own is named by its class; several parts share a class, so
        # divide the class's forward FLOPs by the calls of all parts of that class
        same = [n for n, m in _parts(model).items() if type(m).__name__ == cls
                and _parts(model)[n].__class__ is mod.__class__]
        calls = sum(cc.calls.get(n, 0) for n in same)
        if calls and cls in counts:
            per_call[name] = round(sum(counts[cls].values()) / calls / 1e9, 3)
    out["forward_gflop_per_call"] = per_call
    return out


def run_train(a: argparse.Namespace) -> dict:
    import contextlib

    import torch
    from torch.utils.flop_counter import FlopCounterMode

    torch.manual_seed(0)
    overrides = json.loads(a.model) if a.model else {}
    precision = a.dtype
    loss = quick_loss_overrides(a.recipe) if a.preset_loss else None
    step = RealStep(a.recipe, precision, a.channels_last, a.device, overrides, a.unfused_adam,
                    loss_overrides=loss, compile=a.compile)
    if a.no_reuse:
        step.trainer.reuse_generator_outputs = False  # what-if (the attribute is new)
    batch = step.prepare(synthetic_batch(a.crop, a.batch_size))
    sync = (torch.cuda.synchronize if step.model.parameters().__next__().is_cuda
            else (lambda: None))

    # the training loop's garbage-collector settings, where the tree has them
    try:
        from liet.train.trainer import quiet_gc as loop_context
    except ImportError:
        loop_context = contextlib.nullcontext
    with loop_context():
        # FLOPs of one iteration (also the first warm-up iteration)
        t_first = time.perf_counter()
        with FlopCounterMode(display=False) as fc:
            step(batch)
        first_s = time.perf_counter() - t_first
        flops = fc.get_total_flops()
        tr = getattr(step, "trainer", None)
        detail = _flops_detail(tr, batch) if (tr is not None and a.flops_detail) else {}
        sync()
        warmup_s = []
        for _ in range(a.warmup):
            t_w = time.perf_counter()
            step(batch)
            sync()
            warmup_s.append(time.perf_counter() - t_w)
        times, cpu = [], []
        with OtherLoad() as other:
            for _ in range(a.iters):
                t0, c0 = time.perf_counter(), time.process_time()
                logs = step(batch)
                sync()
                times.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
    st = _stats(times)
    res = {
        "objective": step.description,
        "flops_gflop": flops / 1e9,
        **st,
        "cpu_s_median": statistics.median(cpu),
        # with --compile the compilation happens in the first warm-up iteration(s) (the
        # counted one runs under FlopCounterMode, which torch.compile leaves to eager)
        "first_iteration_s": first_s,
        "warmup_s": [round(x, 3) for x in warmup_s],
        "other_processes_cpu_share": other.share,
        "gflops": flops / 1e9 / st["median_s"],
        "gflops_best": flops / 1e9 / st["min_s"],
        "last_losses": {k: v for k, v in logs.items() if isinstance(v, float)} if logs else {},
    }
    if detail:
        res["flops_detail"] = detail
    return res


def run_infer(a: argparse.Namespace) -> dict:
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    import liet

    torch.manual_seed(0)
    overrides = json.loads(a.model) if a.model else {}
    dev = torch.device(a.device)
    from liet.train import get_method

    model = liet.create_model(get_method(a.recipe).model, **overrides).to(dev).eval()
    if a.channels_last:
        model.to(memory_format=torch.channels_last)
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)

    from liet.runtime import autocast

    out = {}
    for h, w in INFER_SIZES:
        g = torch.Generator().manual_seed(1)
        image = torch.rand(1, 3, h, w, generator=g).to(dev)
        lidar = mask = None
        if model.needs_lidar:
            mask = (torch.rand(1, 1, h, w, generator=g) < 0.3).float().to(dev)
            lidar = torch.rand(1, 1, h, w, generator=g).to(dev) * mask
        if a.channels_last:
            image = image.contiguous(memory_format=torch.channels_last)

        def run(image=image, lidar=lidar, mask=mask):
            with autocast(dev, a.dtype):
                return model.decompose(image, lidar, mask)

        with FlopCounterMode(display=False) as fc:
            run()
        for _ in range(a.warmup):
            run()
        sync()
        times = []
        with OtherLoad() as other:
            for _ in range(a.infer_iters):
                t0 = time.perf_counter()
                run()
                sync()
                times.append(time.perf_counter() - t0)
        st = _stats(times)
        fl = fc.get_total_flops() / 1e9
        out[f"{h}x{w}"] = {"flops_gflop": fl, **st, "gflops": fl / st["median_s"],
                           "other_processes_cpu_share": other.share}
    return out


def worker(a: argparse.Namespace) -> None:
    import torch

    if a.threads > 0:
        torch.set_num_threads(a.threads)
    load0 = os.getloadavg()[0]
    res: dict = {}
    if a.worker == "train":
        res["train"] = run_train(a)
        res["peak_rss_gb"] = _peak_rss_gb()
    else:
        res["infer"] = run_infer(a)
        res["infer_peak_rss_gb"] = _peak_rss_gb()
    res["rss_end_gb"] = _current_rss_gb()
    res["load_before_after"] = [load0, os.getloadavg()[0]]
    res["threads"] = torch.get_num_threads()
    import liet

    res["liet_src"] = str(Path(liet.__file__).resolve().parent.parent)
    print("@@RESULT@@" + json.dumps(res))


# =============================================================================== driver side
def _worker_cmd(a: argparse.Namespace, kind: str) -> list[str]:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", kind,
           "--recipe", a.recipe, "--crop", str(a.crop), "--dtype", a.dtype, "--device", a.device,
           "--iters", str(a.iters), "--warmup", str(a.warmup), "--infer-iters",
           str(a.infer_iters), "--threads", str(a.threads),
           "--batch-size", str(a.batch_size)]
    for flag in ("channels_last", "flops_detail", "unfused_adam", "no_reuse", "compile",
                 "preset_loss"):
        if getattr(a, flag):
            cmd.append("--" + flag.replace("_", "-"))
    if a.model:
        cmd += ["--model", a.model]
    return cmd


def _wait_quiet(a: argparse.Namespace) -> float:
    """Wait (up to ``--wait-timeout`` s) until less than ``--wait-quiet`` of the machine's
    CPU time is busy (sampled over 3 s); returns the seconds waited."""
    if not a.wait_quiet:
        return 0.0
    t0 = time.time()
    while time.time() - t0 < a.wait_timeout:
        share = machine_busy_share(3.0)
        if share is None or share < a.wait_quiet:
            break
        time.sleep(10)
    return time.time() - t0


def _thread_policy():
    """``liet/threads.py`` of this checkout, loaded on its own (torch-free; the driver must
    not import a ``liet`` package that ``LIET_BENCH_SRC`` may replace in the workers)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("_liet_threads", REPO / "liet" / "threads.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _worker_env(a: argparse.Namespace, src: str | None) -> dict[str, str]:
    env = dict(os.environ)
    if a.omp_wait_policy == "auto":  # liet.threads: what the recipes now choose per run
        env.update(_thread_policy().thread_environment(max(a.threads, 0), env))
    elif a.omp_wait_policy == "default":  # libgomp's own (spin, then sleep)
        env.pop("OMP_WAIT_POLICY", None)
    else:
        env.setdefault("OMP_WAIT_POLICY", a.omp_wait_policy)
    # src / LIET_BENCH_SRC: another source tree to benchmark (an A/B comparison), else this one
    src = src if src is not None else os.environ.get("LIET_BENCH_SRC")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (src, str(REPO), env.get("PYTHONPATH")) if p)
    preload = getattr(a, "after_preload", None)
    if preload and (src is None or Path(src).resolve() == REPO):  # what make demo / reproduce run
        if not Path(preload).is_file():
            raise SystemExit(f"bench.py: --after-preload {preload}: no such file")
        env["LD_PRELOAD"] = preload
    return env


def _result(proc_out: str, proc_err: str, code: int, kind: str) -> dict:
    for line in proc_out.splitlines():
        if line.startswith("@@RESULT@@"):
            return json.loads(line[len("@@RESULT@@"):])
    raise RuntimeError(f"benchmark worker ({kind}) failed (exit {code}):\n"
                       f"{proc_out[-4000:]}\n{proc_err[-4000:]}")


def _spawn(a: argparse.Namespace, kind: str, src: str | None = None) -> dict:
    waited = _wait_quiet(a)
    proc = subprocess.run(_worker_cmd(a, kind), env=_worker_env(a, src), cwd=str(REPO),
                          capture_output=True, text=True)
    res = _result(proc.stdout, proc.stderr, proc.returncode, kind)
    res[f"{kind}_waited_for_quiet_s"] = round(waited, 1)
    return res


def _spawn_side_by_side(a: argparse.Namespace, kind: str, srcs: list[str | None]) -> list[dict]:
    """The same worker on each source tree at the same time (one-thread runs: each on one
    core, both under the same load)."""
    waited = _wait_quiet(a)
    procs = [subprocess.Popen(_worker_cmd(a, kind), env=_worker_env(a, src), cwd=str(REPO),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for src in srcs]
    out = []
    for proc in procs:
        o, e = proc.communicate()
        res = _result(o, e, proc.returncode, kind)
        res[f"{kind}_waited_for_quiet_s"] = round(waited, 1)
        res["side_by_side"] = True
        out.append(res)
    return out


def machine_info() -> dict:
    import torch

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
            flags = open("/proc/cpuinfo").read()
        isa = [f for f in ("avx512f", "avx512_bf16", "amx_bf16") if f in flags]
    except OSError:
        isa = []
    return {"cpu": cpu, "logical_cpus": os.cpu_count(), "isa": isa,
            "torch": torch.__version__, "python": platform.python_version(),
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z")}


def _config_record(a: argparse.Namespace) -> dict:
    return {"recipe": a.recipe, "crop": a.crop, "dtype": a.dtype,
            "channels_last": a.channels_last, "device": a.device,
            "batch_size": a.batch_size, "iters": a.iters, "warmup": a.warmup,
            "threads": a.threads,
            "unfused_adam_what_if": a.unfused_adam, "no_reuse_what_if": a.no_reuse,
            "compile": a.compile,
            "loss": "quick preset" if a.preset_loss else "defaults",
            "omp_wait_policy": (os.environ.get("OMP_WAIT_POLICY", a.omp_wait_policy)
                                if a.omp_wait_policy not in ("default", "auto") else a.omp_wait_policy),
            "model": json.loads(a.model) if a.model else {}}


def run_config(a: argparse.Namespace, src: str | None = None) -> dict:
    res = {"config": _config_record(a)}
    if not a.no_train:
        res.update(_spawn(a, "train", src))
    if not a.no_infer:
        r = _spawn(a, "infer", src)
        res["infer"] = r["infer"]
        res["infer_peak_rss_gb"] = r["infer_peak_rss_gb"]
        res.setdefault("load_before_after", r["load_before_after"])
    return res


def _merge_repeats(runs: list[dict]) -> dict:
    """One result from repeated runs of a configuration: the run with the median time, with
    every run's median, load and others' CPU share kept under ``repeats``."""
    if len(runs) == 1:
        return runs[0]
    key = (lambda r: r["train"]["median_s"]) if "train" in runs[0] else \
        (lambda r: r["infer"]["256x256"]["median_s"])
    ordered = sorted(runs, key=key)
    out = dict(ordered[len(ordered) // 2])
    out["repeats"] = [{"median_s": key(r), "load_before_after": r.get("load_before_after"),
                       "others": (r.get("train") or {}).get("other_processes_cpu_share")}
                      for r in runs]
    return out


def run_compare(a: argparse.Namespace, before_src: str) -> tuple[dict, dict]:
    """The configuration on ``before_src`` and on this checkout, measured together:
    one-thread training runs side by side (at the same time, one core each), anything
    else alone, the two trees alternating; ``--repeats`` times."""
    cfg = _config_record(a)
    before, after = {"config": cfg}, {"config": dict(cfg)}
    if not a.no_train:
        b_runs, a_runs = [], []
        for r in range(a.repeats):
            if a.threads == 1 and not a.no_side_by_side:
                rb, ra = _spawn_side_by_side(a, "train", [before_src, str(REPO)])
            else:
                order = [(before_src, b_runs), (str(REPO), a_runs)]
                for src, dest in (order if r % 2 == 0 else order[::-1]):
                    dest.append(_spawn(a, "train", src))
                continue
            b_runs.append(rb)
            a_runs.append(ra)
        before.update(_merge_repeats(b_runs))
        after.update(_merge_repeats(a_runs))
    if not a.no_infer:
        for r in range(a.repeats):
            order = [(before_src, before), (str(REPO), after)]
            for src, dest in (order if r % 2 == 0 else order[::-1]):
                res = _spawn(a, "infer", src)
                old = dest.get("infer", {}).get("256x256", {}).get("median_s")
                if old is None or res["infer"]["256x256"]["median_s"] < old:
                    dest["infer"], dest["infer_peak_rss_gb"] = res["infer"], res["infer_peak_rss_gb"]
                dest.setdefault("load_before_after", res["load_before_after"])
    return before, after


def _resolved_dtype(precision: str, device: str) -> str:
    """``fp32`` / ``bf16`` as given; ``auto`` as :func:`liet.runtime.resolve_precision`
    resolves it on ``device``."""
    from liet.runtime import resolve_device, resolve_precision

    return precision if precision != "auto" else resolve_precision("auto", resolve_device(device))


def quick_preset_configs(device: str = "cpu") -> list[dict]:
    """The quick presets as benchmark settings (``recipes/configs/<recipe>_quick.yaml``:
    model, loss, crop, precision (``auto`` resolved on ``device``), channels_last, threads)."""
    sys.path.insert(0, str(HERE))
    import yaml

    from liet.train.methods import get_method, list_methods

    out = []
    for recipe in list_methods():
        method = get_method(recipe)
        if "quick" not in method.presets:
            continue
        cfg = yaml.safe_load(method.preset_path("quick").read_text())
        out.append({"recipe": recipe, "crop": int(cfg["data"]["crop"]),
                    "dtype": _resolved_dtype(str(cfg.get("precision", "fp32")), device),
                    "channels_last": bool(cfg.get("channels_last")),
                    "threads": int(cfg.get("threads", 0)), "model": json.dumps(cfg.get("model") or {}),
                    "preset_loss": True, "batch_size": int(cfg["data"].get("batch_size", 1))})
    return out


def format_table(results: list[dict]) -> str:
    head = ("recipe", "crop", "dtype", "CL", "train GFLOP", "median s", "min-max s",
            "GFLOP/s", "peak RSS GB", "infer 256 s", "infer 500x600 s", "infer GFLOP/s",
            "others' CPU")
    rows = []
    for r in results:
        c, t, i = r["config"], r.get("train"), r.get("infer", {})
        i256, i500 = i.get("256x256"), i.get("500x600")
        rows.append((
            c["recipe"], str(c["crop"]), c["dtype"], "y" if c["channels_last"] else "n",
            f"{t['flops_gflop']:.0f}" if t else "-",
            f"{t['median_s']:.2f}" if t else "-",
            f"{t['min_s']:.2f}-{t['max_s']:.2f}" if t else "-",
            f"{t['gflops']:.0f}" if t else "-",
            f"{r['peak_rss_gb']:.2f}" if t else "-",
            f"{i256['median_s']:.3f}" if i256 else "-",
            f"{i500['median_s']:.3f}" if i500 else "-",
            f"{i256['gflops']:.0f}" if i256 else "-",
            "/".join("-" if v is None else f"{100 * v:.0f}%" for v in (
                (t or {}).get("other_processes_cpu_share"),
                (i256 or {}).get("other_processes_cpu_share"))),
        ))
    widths = [max(len(h), *(len(row[k]) for row in rows)) for k, h in enumerate(head)]
    note = ("others' CPU: share of the machine's CPU time that other processes used while "
            "the training / 256x256 inference iterations were timed")
    line = lambda cells: "| " + " | ".join(s.rjust(w) for s, w in zip(cells, widths)) + " |"  # noqa: E731
    out = [line(head), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    out += [line(row) for row in rows]
    return "\n".join(out + [note])


def compare_table(base: dict, new: dict) -> str:
    """Markdown table of two sweeps (``--out`` files, or the two halves of a
    ``--compare-src`` run): times, the speed-up in iterations per second, the executed
    FLOPs of an iteration, memory and the machine's load."""
    def key(r):
        c = r["config"]
        return (c["recipe"], c["crop"], c["dtype"], c["channels_last"], c.get("threads"))

    def load(r):
        lb = r.get("load_before_after")
        return "-" if not lb else f"{lb[0]:.1f}/{lb[1]:.1f}"

    old = {key(r): r for r in base["results"]}
    rows = ["| recipe | crop | dtype | CL | threads | s / it before | s / it after | it/s speed-up | "
            "GFLOP / it before / after | GFLOP/s after | peak RSS GB before / after | "
            "infer 256 s before / after | load before / after run | side by side |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in new["results"]:
        b = old.get(key(r))
        if b is None:
            continue
        rec, crop, dtype, cl, threads = key(r)
        bt, at = b.get("train"), r.get("train")
        if bt and at:
            t0, t1 = bt["median_s"], at["median_s"]
            train = (f"{t0:.3f} | {t1:.3f} | {t0 / t1:.2f}x | "
                     f"{bt['flops_gflop']:.1f} / {at['flops_gflop']:.1f} | {at['gflops']:.0f} | "
                     f"{b['peak_rss_gb']:.2f} / {r['peak_rss_gb']:.2f}")
        else:
            train = "- | - | - | - | - | -"
        bi, ai = (b.get("infer") or {}).get("256x256"), (r.get("infer") or {}).get("256x256")
        infer = f"{bi['median_s']:.3f} / {ai['median_s']:.3f}" if bi and ai else "-"
        rows.append(f"| {rec} | {crop} | {dtype} | {'y' if cl else 'n'} | {threads} | {train} | "
                    f"{infer} | {load(b)} ; {load(r)} | {'y' if r.get('side_by_side') else 'n'} |")
    return "\n".join(rows)


def paper_sweep() -> list[tuple[str, int, str, bool]]:
    """``--sweep paper``: (recipe, crop, dtype, channels_last) of every registered method at
    crop 128 (fp32; bf16 + channels_last) and 256 (bf16 + channels_last), plus usi3d's fp32
    crop 256, the size of the reference's published timings."""
    from liet.train.methods import list_methods

    rows = []
    for recipe in list_methods():
        rows += [(recipe, 128, "fp32", False), (recipe, 128, "bf16", True)]
        if recipe == "usi3d":
            rows.append((recipe, 256, "fp32", False))
        rows.append((recipe, 256, "bf16", True))
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    if _has_method_registry():
        from liet.train.methods import list_methods
        methods = list_methods()
    else:  # a worker on an older benchmarked tree
        methods = ["usi3d", "iid_li", "liet"]
    p.add_argument("--recipe", default="usi3d", choices=methods,
                   help="a registered training method (liet.train.methods)")
    p.add_argument("--crop", type=int, default=128)
    p.add_argument("--dtype", default="fp32", choices=("auto", "fp32", "bf16"),
                   help="auto: bf16 where the device computes it natively, else fp32 "
                        "(liet.runtime.resolve_precision); the results name the one run")
    p.add_argument("--channels-last", action="store_true")
    p.add_argument("--device", default="cpu")
    p.add_argument("--iters", type=int, default=5, help="timed training iterations")
    p.add_argument("--warmup", type=int, default=2, help="warm-up iterations (after the counted one)")
    p.add_argument("--infer-iters", type=int, default=10)
    p.add_argument("--batch-size", type=int, default=1)
    p.add_argument("--threads", type=int, default=2, help="torch.set_num_threads (0: default)")
    p.add_argument("--model", default="", help="JSON overrides for liet.create_model")
    p.add_argument("--preset-loss", action="store_true",
                   help="the loss section of recipes/configs/<recipe>_quick.yaml (e.g. LIET's "
                        "vgg: 0) instead of the loss config's defaults")
    p.add_argument("--omp-wait-policy", default="auto",
                   choices=("auto", "PASSIVE", "ACTIVE", "default"),
                   help="OMP_WAIT_POLICY of the workers: 'auto' (default): liet.threads' choice "
                        "for --threads (PASSIVE for one thread, libgomp's default for more), "
                        "as the recipes make it; 'default': unset. A value in the environment "
                        "wins.")
    p.add_argument("--unfused-adam", action="store_true",
                   help="what-if: the per-tensor Adam loop (optim.fused=false) instead of the "
                        "trainer's default fused Adam")
    p.add_argument("--no-reuse", action="store_true",
                   help="what-if: the G step recomputes the D step's generator outputs "
                        "(GANTrainer.reuse_generator_outputs=False)")
    p.add_argument("--compile", action="store_true",
                   help="torch.compile the networks (the trainer's compile: true); the first "
                        "iteration's time (first_iteration_s) includes the compilation")
    p.add_argument("--wait-quiet", type=float, default=0.0, metavar="SHARE",
                   help="before each worker, wait until less than SHARE (e.g. 0.1) of the "
                        "machine's CPU time is busy")
    p.add_argument("--wait-timeout", type=float, default=1800.0)
    p.add_argument("--no-train", action="store_true")
    p.add_argument("--no-infer", action="store_true")
    p.add_argument("--flops-detail", action="store_true",
                   help="FLOPs per step (D, G) and per network part")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--sweep", nargs="?", const="paper", choices=("paper", "quick"), default=None,
                   help="run a matrix: 'paper' (default; the RESULTS.md matrix of paper-size "
                        "networks) or 'quick' (the three quick presets as configured in "
                        "recipes/configs/*_quick.yaml; training only unless --infer)")
    p.add_argument("--infer", action="store_true", help="with --sweep quick: also inference")
    p.add_argument("--compare-src", metavar="DIR", default=None,
                   help="also benchmark the liet source tree DIR (e.g. a worktree of an "
                        "earlier commit) and print before (DIR) / after (this checkout); "
                        "one-thread runs go side by side")
    p.add_argument("--repeats", type=int, default=1,
                   help="with --compare-src: measure each configuration this many times")
    p.add_argument("--no-side-by-side", action="store_true",
                   help="with --compare-src: one-thread runs one after the other, too")
    p.add_argument("--after-preload", metavar="LIB", default=None,
                   help="with --compare-src: preload LIB (e.g. tcmalloc, as make demo and make "
                        "reproduce do) in this checkout's workers only")
    p.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    p.add_argument("--compare", nargs=2, type=Path, metavar=("BEFORE.json", "AFTER.json"),
                   help="print a markdown table comparing two --sweep --out files")
    p.add_argument("--worker", choices=("train", "infer"), help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.compare:
        print(compare_table(*(json.loads(f.read_text()) for f in a.compare)))
        return 0
    if a.worker:
        worker(a)
        return 0
    a.dtype = _resolved_dtype(a.dtype, a.device)  # workers of older trees know no "auto"
    if a.sweep == "quick":
        configs = quick_preset_configs(a.device)
        if not a.infer:
            a.no_infer = True
    elif a.sweep == "paper":
        configs = [{"recipe": r, "crop": c, "dtype": d, "channels_last": cl}
                   for r, c, d, cl in paper_sweep()]
    else:
        configs = [{}]
    before_src = str(Path(a.compare_src).resolve()) if a.compare_src else None
    results, before_results = [], []
    for conf in configs:
        b = argparse.Namespace(**{**vars(a), **conf})
        if conf:
            print(f"[bench] {b.recipe} crop {b.crop} {b.dtype}"
                  f"{' channels_last' if b.channels_last else ''} threads {b.threads} ...",
                  file=sys.stderr, flush=True)
        if before_src:
            rb, ra = run_compare(b, before_src)
            before_results.append(rb)
            results.append(ra)
        else:
            results.append(run_config(b))
    obj = {"machine": machine_info(), "results": results}
    if before_src:
        obj["before"] = {"src": before_src, "results": before_results}
        obj["after_src"] = str(REPO)
        obj["after_preload"] = a.after_preload
    if not a.sweep and not before_src:
        obj = {"machine": machine_info(), **results[0]}
    if a.out:
        a.out.write_text(json.dumps(obj, indent=1))
    if a.json:
        print(json.dumps(obj))
        return 0
    m = obj["machine"]
    print(f"{m['cpu']} ({m['logical_cpus']} logical CPUs, {', '.join(m['isa'])}), "
          f"torch {m['torch']}, {m['date']}")
    if before_src:
        print(f"before: {before_src}\nafter:  {REPO}")
        print(compare_table({"results": before_results}, {"results": results}))
    else:
        print(format_table(results))
    for r in results:
        t = r.get("train")
        if t:
            print(f"{r['config']['recipe']}: {t['objective']}")
        if t and "flops_detail" in t:
            print(json.dumps(t["flops_detail"], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
