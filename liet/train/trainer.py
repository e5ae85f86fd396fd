"""The training loop every recipe shares: setup, GAN iterations, logging, checkpoints.

A :class:`GANTrainer` trains one registered method (:mod:`liet.train.methods`): it builds
the method's model with :func:`liet.models.create_model` from the config's typed ``model``
section, the objective from its ``loss`` section, and runs the loop.

One iteration (the reference's schedule):

1. discriminator step: the objective makes the generator's outputs under
   ``torch.no_grad()`` and scores them; backward; gradients all-reduced across processes;
   ``Adam`` step of the discriminator side;
2. generator step: the discriminators' parameters are frozen (``requires_grad=False``, so
   no discriminator gradient is computed), every term of the objective; backward;
   all-reduce; ``Adam`` step of the generator side;
3. both ``StepLR`` schedulers step.

Before each backward the step's loss values (averaged over processes) are checked: a NaN
or inf stops the run with :class:`NonFiniteLossError` naming the term and the step, and
nothing is saved, so the last checkpoint on disk is the last good one.

Setup checks everything a user can get wrong (the device, the resume file, the data
folders, the method's own checks such as LIET's VGG weights) *before* the run directory
is made, so a bad ``data.root`` or ``resume`` leaves nothing behind.

SIGINT / SIGTERM (Ctrl-C, ``kill``): the step in progress completes, a checkpoint of it is
written and :class:`TrainingInterrupted` is raised (the recipe prints the resume command
and exits with 130 / 143); a second signal stops at once, keeping the last checkpoint. The
DataLoader workers ignore both, so a signal to the whole process group (``timeout``, a
scheduler) stops the run the same way.

Run directory (rank 0 writes it): ``config.yaml`` (the config as run), ``log.jsonl``
(:mod:`liet.train.logging`), ``images/step_XXXXXXX.png`` (:mod:`liet.train.visuals`),
``checkpoints/model.safetensors`` and ``checkpoints/resume.pt``
(:mod:`liet.train.checkpoint`), ``tensorboard/`` when enabled.

Exact resume: data order and augmentation are functions of (seed, step)
(:mod:`liet.train.data`), the RNG states of every process are saved and restored, and
periodic images and evaluations run under ``torch.random.fork_rng`` so they never move
the training RNG. With ``deterministic=true`` (and on CPU in any case) a run killed at
any moment and resumed logs the same losses as an uninterrupted run.
"""

from __future__ import annotations

import contextlib
import gc
import math
import os
import random
import shlex
import signal
import threading
import time
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from liet.data import DatasetError, PairedDataset, domain_dataset
from liet.eval import evaluate_model
from liet.eval.densifier import (
    DEFAULT_HOLDOUT,
    densifier_diagnostics,
    densifier_warnings,
    has_densifier,
)
from liet.eval.lidar_path import (
    INVERTED_BELOW,
    has_lidar_path,
    lidar_path_diagnostics,
    lidar_path_warnings,
)
from liet.models import create_model, model_config
from liet.runtime import DeviceError, autocast, resolve_precision

from .checkpoint import (
    CHECKPOINT_DIR,
    MODEL_FILE,
    RESUME_FILE,
    capture_rng_state,
    load_resume_state,
    resolve_resume,
    restore_rng_state,
    run_dir_of_resume,
    save_model_atomic,
    save_resume_state,
)
from .compile import compile_networks
from .config import ConfigError, TrainConfig, config_to_dict, dump_config, model_overrides
from .data import build_train_loader, derive_seed, resolve_data_roots
from .distributed import (
    DistEnv,
    all_reduce_gradients,
    all_reduce_mean,
    barrier,
    broadcast_module,
    broadcast_object,
    destroy_distributed,
    gather_objects,
    init_distributed,
    parameter_checksum,
)
from .logging import LOG_FILE, RunLogger, truncate_log
from .methods import Method
from .reuse import GeneratorReuse
from .visuals import save_grid

__all__ = ["GANTrainer", "NonFiniteLossError", "TrainingInterrupted", "quiet_gc",
           "resume_command", "seed_everything"]

#: A discriminator whose loss on one translation's pair stays below this share of an
#: undecided discriminator's is winning. Measured (docs/lidar_path.md): seed 1 of anchored
#: LIET, which collapses, falls below it at step 290 (D_R against x_RL; 16 % at step 300);
#: seed 0, which recovers, never goes below 39 % (D_R against x_RL at step 190) over
#: windows of 10 logs.
DISCRIMINATOR_WINS_BELOW = 0.25


class NonFiniteLossError(FloatingPointError):
    """A loss term became NaN or inf; the run stops before the step is applied."""

    def __init__(self, term: str, step: int, value: float, checkpoint: Path | None) -> None:
        self.term, self.step, self.value = term, step, value
        kept = f"the last good checkpoint is {checkpoint}" if checkpoint else "no checkpoint was saved yet"
        super().__init__(f"non-finite loss term {term!r} = {value} at step {step}; "
                         f"training stopped ({kept})")


class TrainingInterrupted(Exception):
    """SIGINT / SIGTERM stopped training.

    Attributes:
        signum: the signal.
        step: the last completed step.
        checkpoint: the resume file to continue from (``None``: none was written yet).
        saved_now: whether ``checkpoint`` holds ``step`` (``False`` after a second signal,
            which stops at once).
        resume: the command that continues the run (``None`` without a checkpoint).
        exit_code: ``128 + signum`` (130 for SIGINT, 143 for SIGTERM).
    """

    def __init__(self, signum: int, step: int, checkpoint: Path | None, saved_now: bool,
                 resume: str | None) -> None:
        self.signum, self.step, self.checkpoint = signum, step, checkpoint
        self.saved_now, self.exit_code = saved_now, 128 + signum
        self.resume = resume if checkpoint is not None else None
        name = signal.Signals(signum).name
        if saved_now:
            text = f"{name}: training stopped after step {step}; checkpoint saved: {checkpoint}"
        elif checkpoint is not None:
            text = (f"{name} again: training stopped at once during step {step + 1}; the last "
                    f"checkpoint is {checkpoint}")
        else:
            text = f"{name} again: training stopped at once; no checkpoint was saved yet"
        super().__init__(text)


def resume_command(method: Method, run_dir: Path, world_size: int = 1) -> str:
    """The command line that continues the run in ``run_dir`` exactly."""
    script = method.script
    if script is not None:
        try:
            rel = os.path.relpath(script)
            launcher = rel if not rel.startswith("..") else str(script)
        except ValueError:  # another drive (Windows)
            launcher = str(script)
        prog = ([f"torchrun --nproc_per_node={world_size}"] if world_size > 1 else ["python"])
        prog.append(shlex.quote(launcher))
    else:
        prog = ([f"torchrun --nproc_per_node={world_size} -m liet.train"] if world_size > 1
                else ["python -m liet.train"]) + [method.name]
    config = shlex.quote(str(run_dir / "config.yaml"))
    return " ".join([*prog, "--config", config, f"resume={shlex.quote(str(run_dir))}"])


def seed_everything(seed: int) -> None:
    """Seed python, numpy and torch (all devices)."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def _fused_adam_supported(device: torch.device) -> bool:
    """Whether torch's fused Adam runs on ``device`` (CPU and CUDA in current torch)."""
    try:
        p = torch.zeros(1, device=device, requires_grad=True)
        p.grad = torch.zeros_like(p)
        torch.optim.Adam([p], fused=True).step()
    except (RuntimeError, ValueError, TypeError):
        return False
    return True


def _to_device(batch: dict[str, Any], device: torch.device, channels_last: bool) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in batch.items():
        if isinstance(v, Tensor) and v.is_floating_point():
            v = v.to(device, non_blocking=True)
            if channels_last and v.ndim == 4:
                v = v.contiguous(memory_format=torch.channels_last)
        out[k] = v
    return out


@contextlib.contextmanager
def quiet_gc(threshold: int = 20_000) -> Iterator[None]:
    """Python's cyclic garbage collector, tuned for a training loop (restored on exit).

    An iteration of the small presets allocates tens of thousands of short-lived Python
    objects (tensors, autograd nodes, the objectives' dicts), which with the default
    thresholds (700, 10, 10) start a collection every few hundred of them, and every
    hundredth collection walks every object of the process -- the model, its parameters,
    the imported modules. Here the objects alive when training starts are frozen
    (``gc.freeze``: never walked again) and a young collection waits for ``threshold``
    new objects. Nothing lives in reference cycles from one iteration to the next (the
    autograd graph is freed by reference counting), so memory is the same; the time the
    collector took is ~3 % of a quick-preset iteration (``benchmarks/RESULTS.md``).
    """
    old = gc.get_threshold()
    gc.collect()
    gc.freeze()
    gc.set_threshold(threshold, old[1], old[2])
    try:
        yield
    finally:
        gc.set_threshold(*old)
        gc.unfreeze()


class GANTrainer:
    """Trains one registered method under its config.

    Args:
        cfg: the method's config (``method.config_class``: typed ``model`` and ``loss``).
        method: the method (:func:`liet.train.methods.get_method`).

    Use :meth:`setup`, then :meth:`train`; :meth:`cleanup` at the end (also on errors).
    """

    def __init__(self, cfg: TrainConfig, method: Method) -> None:
        self.cfg = cfg
        self.method = method
        self.recipe = method.name
        self.model_name = method.model
        self.env = DistEnv()
        self.step = 0
        #: wall seconds the training loop has taken to reach :attr:`step`, over every session
        #: of the run (checkpointed, restored on resume; work lost to a kill is not counted);
        #: ``None`` once resumed from a file written before the recipes kept this clock
        self.train_seconds: float | None = 0.0
        self._clock_start: tuple[float, float | None] | None = None  # (perf_counter, seconds)
        self.run_dir: Path | None = None
        self.logger: RunLogger | None = None
        self.last_checkpoint: Path | None = None
        self._batch: dict[str, Any] | None = None
        self._last_eval: tuple[int, dict[str, Any]] | None = None
        self._signal: int | None = None
        self._aa_history: list[tuple[int, float]] = []  # (step, test L_AA) of the evaluations
        self._rank_corrs: list[float] = []  # diag/rank_corr of the logged steps
        self._warned_inverted = False
        self._d_adv_parts: dict[str, list[float]] = {}  # diag/d_adv/<translation> logged
        self._warned_winning: set[str] = set()

    # ================================================================ setup
    def setup(self, evaluates: bool | None = None) -> None:
        """Check the inputs; then process group, model, objective, optimisers, resume, run
        directory, data, logs.

        Args:
            evaluates: whether the test split will be scored (checked up front); default:
                ``eval_every > 0``.

        Raises:
            ConfigError: a key whose value cannot work (the device, ``resume``, ``run_dir``,
                ``data.*``, a resume file of another config), before anything is written;
                the method's own check raises its error (LIET: ``VGGWeightsError``).
        """
        cfg = self.cfg
        if cfg.threads > 0:
            torch.set_num_threads(cfg.threads)
        try:
            self.env = env = init_distributed(cfg.device)
        except DeviceError as e:
            raise ConfigError(f"device: {e}") from None
        if cfg.deterministic:
            torch.use_deterministic_algorithms(True, warn_only=True)
            torch.backends.cudnn.benchmark = False
            if env.device.type == "cuda":
                os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
        # --- everything that can fail on the user's input, before anything is written
        resume_file = self._resolve_resume() if env.is_main else None
        resume_file = broadcast_object(env, resume_file)
        if env.is_main:
            self._check_run_dir(resume_file)
        if self.method.check_loss is not None:
            self.method.check_loss(cfg.loss)
        self._check_data(cfg.eval_every > 0 if evaluates is None else evaluates)

        # same initial weights on every rank (and broadcast from rank 0 to be sure)
        seed_everything(cfg.seed)
        self.build_networks()
        if resume_file is not None:
            self._load_resume(Path(str(resume_file)))
        else:
            seed_everything(derive_seed(cfg.seed, "train", env.rank))

        run_dir = self._make_run_dir(resume_file) if env.is_main else None
        self.run_dir = Path(str(broadcast_object(env, run_dir)))
        self.loader, self.sampler, _ = build_train_loader(cfg.data, env, cfg.seed, self.step,
                                                          cfg.iters)
        if env.is_main:
            header = (f"liet {self.recipe} run: the config as run ({datetime.now():%Y-%m-%d %H:%M:%S})\n"
                      f"resume: {resume_command(self.method, self.run_dir, env.world_size)}")
            dump_config(cfg, self.run_dir / "config.yaml", header)
            if self.step:
                truncate_log(self.run_dir / LOG_FILE, self.step)
        self.logger = RunLogger(self.run_dir, env.is_main, cfg.iters, self.step,
                                tensorboard=cfg.tensorboard, progress=cfg.progress)
        if env.is_main:
            n_g = sum(p.numel() for p in self.g_params)
            n_d = sum(p.numel() for p in self.d_params)
            what = f"resumed at step {self.step}" if self.step else "new run"
            self.logger.write(
                f"[{self.recipe}] {what} in {self.run_dir} | {self.model_name}: {n_g:,} generator + "
                f"{n_d:,} discriminator parameters | {env.world_size} process(es) on {env.device} | "
                f"precision {self.precision}{' (auto)' if cfg.precision == 'auto' else ''} | "
                f"terms: {', '.join(self.objective.generator_term_names)}")
        barrier(env)

    def build_networks(self) -> None:
        """The model (``create_model`` of the method's model with ``cfg.model``) on the
        device, the objective (from ``cfg.loss``), the parameter lists and the optimisers."""
        cfg, env = self.cfg, self.env
        model = create_model(self.model_name, **model_overrides(cfg.model))
        model.to(env.device)
        if cfg.channels_last:
            model.to(memory_format=torch.channels_last)
        broadcast_module(env, model)
        self.model = model
        self.objective = self.method.make_objective(cfg.loss).to(env.device)
        self.g_params = [p for p in model.generator_parameters() if p.requires_grad]
        self.d_params = [p for p in model.discriminator_parameters() if p.requires_grad]
        self.build_optimizers(cfg.optim, env.device)
        self.compile_networks()

    def compile_networks(self) -> None:
        """``cfg.compile``: ``torch.compile`` the model's networks (:mod:`liet.train.compile`);
        the first iteration's time (the compilation) is then logged."""
        self._compiled = None
        if not getattr(self.cfg, "compile", False):
            return
        log = self.logger.write if self.logger is not None else None
        self._compiled = compile_networks(self.model, log=log)

    def build_optimizers(self, o: Any, device: torch.device) -> None:
        """Adam + StepLR for ``g_params`` and ``d_params`` from an :class:`OptimConfig`
        (fused where torch has the kernel for ``device`` and ``o.fused``)."""
        adam = {"lr": o.lr, "betas": (o.beta1, o.beta2), "weight_decay": o.weight_decay,
                "fused": True if o.fused and _fused_adam_supported(device) else None}
        self.opt_g = torch.optim.Adam(self.g_params, **adam)
        self.opt_d = torch.optim.Adam(self.d_params, **adam)
        self.sched_g = torch.optim.lr_scheduler.StepLR(self.opt_g, o.lr_step, o.lr_gamma)
        self.sched_d = torch.optim.lr_scheduler.StepLR(self.opt_d, o.lr_step, o.lr_gamma)

    def _resolve_resume(self) -> Path | None:
        cfg = self.cfg
        if cfg.resume == "auto" and cfg.run_dir is not None:
            path = Path(cfg.run_dir) / CHECKPOINT_DIR / RESUME_FILE
            return path if path.is_file() else None
        try:
            return resolve_resume(cfg.resume, cfg.out_dir, prefix=f"{self.recipe}-")
        except FileNotFoundError as e:
            raise ConfigError(str(e)) from None

    def _check_run_dir(self, resume_file: Path | None) -> None:
        cfg = self.cfg
        if cfg.run_dir is not None and resume_file is None:
            run_dir = Path(cfg.run_dir).expanduser()
            if (run_dir / CHECKPOINT_DIR / RESUME_FILE).exists():
                raise ConfigError(
                    f"run_dir={run_dir} already holds a checkpoint: continue it with resume=auto "
                    "(or resume=<dir>), or choose another run_dir")

    def _check_data(self, evaluates: bool) -> None:
        """Open the training data (and the test split if it will be scored): a missing or
        malformed folder is a :class:`ConfigError` naming the key and the path."""
        data = self.cfg.data
        root, domains = resolve_data_roots(data)
        checks = [("data.root", lambda: PairedDataset(root, data.train_split, ground_truth=False))]
        domain_key = "data.domains" if data.domains is not None else "data.root"
        checks += [(domain_key, lambda d=d: domain_dataset(domains, d)) for d in ("albedo", "shade")]
        if evaluates:
            checks.append(("data.test_split",
                           lambda: PairedDataset(root, data.test_split, ground_truth=False)))
        for key, check in checks:
            try:
                check()
            except DatasetError as e:
                raise ConfigError(f"{key}: {e}") from None

    def _make_run_dir(self, resume_file: Path | None) -> Path:
        cfg = self.cfg
        if cfg.run_dir is not None:
            self._check_run_dir(resume_file)
            run_dir = Path(cfg.run_dir).expanduser()
        elif resume_file is not None:
            run_dir = run_dir_of_resume(Path(resume_file))
        else:
            base = Path(cfg.out_dir).expanduser() / f"{self.recipe}-{datetime.now():%Y%m%d-%H%M%S}"
            run_dir, n = base, 1
            while run_dir.exists():
                run_dir = base.with_name(f"{base.name}-{n}")
                n += 1
        run_dir.mkdir(parents=True, exist_ok=True)
        return run_dir.resolve()

    def _load_resume(self, path: Path) -> None:
        try:
            state = load_resume_state(path)
        except (FileNotFoundError, RuntimeError) as e:
            raise ConfigError(f"resume: {e}") from None
        if state.get("recipe") != self.recipe:
            raise ConfigError(f"resume: {path} was written by recipe {state.get('recipe')!r}, "
                              f"not {self.recipe!r}")
        saved = dict(state.get("model_config") or {})
        if saved.pop("name", self.model_name) != self.model_name or (
                _normalized(self.model_name, saved) != _normalized(self.model_name, self.model.config)):
            raise ConfigError(
                f"resume: {path}: the checkpoint's model config {state.get('model_config')} "
                f"differs from this run's {self.model.config}; resume with the same model.* "
                "settings")
        self.model.load_state_dict(state["model"])
        self.opt_g.load_state_dict(state["optim_g"])
        self.opt_d.load_state_dict(state["optim_d"])
        self.sched_g.load_state_dict(state["sched_g"])
        self.sched_d.load_state_dict(state["sched_d"])
        self.step = int(state["step"])
        seconds = state.get("train_seconds")  # older files: unknown, and it stays unknown
        self.train_seconds = None if seconds is None else float(seconds)
        rng = state.get("rng") or []
        if len(rng) == self.env.world_size:
            restore_rng_state(rng[self.env.rank])
        else:  # a different number of processes: continue reproducibly, if not identically
            seed_everything(derive_seed(self.cfg.seed, "train", self.env.rank, self.step))
        self.last_checkpoint = path

    # ================================================================ the loop
    @contextlib.contextmanager
    def _stop_on_signals(self) -> Iterator[None]:
        """SIGINT / SIGTERM set a flag the loop checks after each step (a second one raises
        :class:`TrainingInterrupted` at once); the previous handlers come back afterwards."""
        if threading.current_thread() is not threading.main_thread():
            yield  # signal handlers can only be set from the main thread
            return

        def handler(signum: int, frame: Any) -> None:
            if self._signal is not None:
                raise TrainingInterrupted(signum, self.step, self.last_checkpoint, False,
                                          self._resume_command())
            self._signal = signum
            if self.logger is not None:
                self.logger.write(f"[{self.recipe}] {signal.Signals(signum).name}: stopping after "
                                  f"step {self.step + 1} with a checkpoint (again: stop at once)")

        previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield
        finally:
            for s, h in previous.items():
                signal.signal(s, h)

    def _interrupted(self) -> int | None:
        """The signal that asked to stop on any rank (all ranks agree), or ``None``."""
        if not self.env.distributed:
            return self._signal
        flag = torch.tensor([float(self._signal or 0)], device=self.env.device)
        torch.distributed.all_reduce(flag, op=torch.distributed.ReduceOp.MAX)
        return int(flag.item()) or None

    def _resume_command(self) -> str | None:
        if self.run_dir is None:
            return None
        return resume_command(self.method, self.run_dir, self.env.world_size)

    @property
    def precision(self) -> str:
        """The precision the forward passes run in: ``cfg.precision`` with ``auto``
        resolved on the run's device (:func:`liet.runtime.resolve_precision`)."""
        return resolve_precision(self.cfg.precision, self.env.device)

    def _autocast(self) -> contextlib.AbstractContextManager:
        return autocast(self.env.device, self.precision)

    @contextlib.contextmanager
    def _side_rng(self) -> Iterator[None]:
        """Run something (images, evaluation) without moving the training RNG."""
        devices = [self.env.device] if self.env.device.type == "cuda" else []
        with torch.random.fork_rng(devices=devices):
            yield

    def _checked(self, side: str, total: Tensor, logs: dict[str, float]) -> dict[str, float]:
        """Average ``logs`` (+ total) over processes and stop on a non-finite value."""
        values = {f"{side}/{k}": v for k, v in logs.items()}
        values[f"{side}/total"] = float(total.detach())
        if self.env.distributed:
            t = all_reduce_mean(self.env, torch.tensor(list(values.values()), dtype=torch.float64,
                                                       device=self.env.device))
            values = dict(zip(values, t.tolist()))
        for name, v in values.items():
            if not math.isfinite(v):
                err = NonFiniteLossError(name, self.step + 1, v, self.last_checkpoint)
                if self.logger is not None:
                    self.logger.event(self.step + 1, error=str(err), term=name)
                    self.logger.write(f"[{self.recipe}] {err}")
                raise err
        return values

    #: Reuse the D step's generator outputs in the G step (:mod:`liet.train.reuse`; exact:
    #: the same losses, gradients and updates). A switch for benchmarks and tests.
    reuse_generator_outputs: bool = True

    def _step_reuse(self) -> GeneratorReuse | None:
        if not self.reuse_generator_outputs:
            return None
        reuse = getattr(self, "_reuse", None)
        if reuse is None or reuse.model is not self.model:
            reuse = self._reuse = GeneratorReuse(self.model)
        return reuse

    def train_step(self, batch: dict[str, Any]) -> dict[str, float]:
        """One discriminator step and one generator step on ``batch``; returns the log values.

        The G step reuses the generator outputs the D step computed (same weights, same
        inputs: :mod:`liet.train.reuse`), unless ``reuse_generator_outputs`` is off.
        """
        model, obj = self.model, self.objective
        model.train()
        reuse = self._step_reuse()
        step = reuse.step() if reuse is not None else contextlib.nullcontext()
        record = reuse.record if reuse is not None else contextlib.nullcontext
        replay = reuse.replay if reuse is not None else contextlib.nullcontext
        with step:
            # -- discriminator
            for p in self.d_params:
                p.requires_grad_(True)
            self.opt_d.zero_grad(set_to_none=True)
            with self._autocast(), record():
                d_total, d_logs = obj.discriminator_loss(model, batch)
            values = self._checked("d", d_total, d_logs)
            d_total.backward()
            all_reduce_gradients(self.env, self.d_params)
            self.opt_d.step()
            # -- generator (discriminators frozen)
            for p in self.d_params:
                p.requires_grad_(False)
            try:
                self.opt_g.zero_grad(set_to_none=True)
                with self._autocast(), replay():
                    g_total, g_logs = obj.generator_loss(model, batch)
                values.update(self._checked("g", g_total, g_logs))
                g_total.backward()
                all_reduce_gradients(self.env, self.g_params)
                self.opt_g.step()
            finally:
                for p in self.d_params:
                    p.requires_grad_(True)
        values["lr/g"] = self.sched_g.get_last_lr()[0]
        values["lr/d"] = self.sched_d.get_last_lr()[0]
        self.sched_g.step()
        self.sched_d.step()
        return values

    def _due(self, every: int, last: bool = False) -> bool:
        return (every > 0 and self.step % every == 0) or last

    def _out_of_time(self, started: float) -> bool:
        """Whether ``max_train_minutes`` have passed (on any rank: all ranks agree)."""
        limit = self.cfg.max_train_minutes
        if limit is None:
            return False
        late = float(time.perf_counter() - started > 60.0 * limit)
        if self.env.distributed:
            late = float(all_reduce_mean(self.env, torch.tensor([late], device=self.env.device)))
        return late > 0

    def train(self) -> None:
        """Run the iterations from the current step to ``cfg.iters`` (or the time limit).

        Every ``save_every`` / ``log_every`` / ``image_every`` / ``eval_every`` iterations,
        and at the last one, it checkpoints / logs / writes a PNG grid / evaluates.
        """
        cfg, env = self.cfg, self.env
        assert self.logger is not None, "call setup() first"
        with self._stop_on_signals(), quiet_gc():
            self._train_loop(cfg, env)

    def _train_loop(self, cfg: TrainConfig, env: DistEnv) -> None:
        assert self.logger is not None
        t0, n0 = time.perf_counter(), self.step
        self._clock_start = (t0, self.train_seconds)
        try:
            self._steps(cfg, env, t0, n0)
        finally:
            self._tick()
            self._clock_start = None

    def _tick(self) -> None:
        """Bring :attr:`train_seconds` up to now (inside the loop; an unknown clock stays
        unknown)."""
        if self._clock_start is not None and self._clock_start[1] is not None:
            t0, seconds0 = self._clock_start
            self.train_seconds = seconds0 + time.perf_counter() - t0

    def _steps(self, cfg: TrainConfig, env: DistEnv, t0: float, n0: int) -> None:
        assert self.logger is not None
        for batch in self.loader:
            if self.step >= cfg.iters:
                break
            batch = _to_device(batch, env.device, cfg.channels_last)
            self._batch = batch
            self.objective.step = self.step  # term schedules (Objective.weight_factor)
            t_step = time.perf_counter()
            values = self.train_step(batch)
            if self.step == n0 and getattr(self, "_compiled", None) is not None:
                self.logger.write(f"[{self.recipe}] compile: the first iteration took "
                                  f"{time.perf_counter() - t_step:.1f} s (compilation included)")
            self.step += 1
            stop = self._out_of_time(t0)
            last = self.step == cfg.iters or stop
            # everything a step writes comes before its checkpoint: a run killed before the
            # checkpoint redoes the whole step, one killed after it has all of it
            if self._due(cfg.log_every, last):
                values["time/it_s"] = (time.perf_counter() - t0) / max(1, self.step - n0)
                self._tick()
                if self.train_seconds is not None:
                    values["time/train_s"] = self.train_seconds
                values.update({f"diag/{k}": v for k, v in self.objective.step_diagnostics().items()})
                self._watch_rank_corr(values.get("diag/rank_corr"))
                self._watch_discriminators(values)
                self.logger.log(self.step, values)
            self.logger.progress(self.step, {"g": values["g/total"], "d": values["d/total"]})
            if env.is_main and cfg.image_every > 0 and self._due(cfg.image_every, last):
                self.save_images(batch)
            if cfg.eval_every > 0 and self._due(cfg.eval_every, last):
                self.evaluate()
            if self._due(cfg.save_every, last):
                self.save_checkpoint()
            self.after_step(self.step)
            signum = self._interrupted()
            if signum is not None:  # SIGINT / SIGTERM: this step is done; checkpoint it, stop
                path = self.last_checkpoint if self._due(cfg.save_every, last) else self.save_checkpoint()
                self.logger.close_progress()
                raise TrainingInterrupted(signum, self.step, path, True, self._resume_command())
            if stop:
                self.logger.write(f"[{self.recipe}] max_train_minutes={cfg.max_train_minutes} "
                                  f"reached: stopped at step {self.step} of {cfg.iters}; "
                                  f"continue with: {self._resume_command()}")
                break
        self.logger.close_progress()

    def _watch_rank_corr(self, corr: float | None, window: int = 10) -> None:
        """Warn once when the LiDAR path's batch rank correlation (``diag/rank_corr``),
        averaged over the last ``window`` logged steps, says it is inverted: visible within
        minutes, long before the first test evaluation."""
        if corr is None or not math.isfinite(corr) or self._warned_inverted:
            return
        self._rank_corrs.append(corr)
        recent = self._rank_corrs[-window:]
        if len(recent) == window and sum(recent) / window < INVERTED_BELOW:
            self._warned_inverted = True
            if self.logger is not None:
                self.logger.write(
                    f"[{self.recipe}] step {self.step}: WARNING inverted LiDAR path: gray x_RL "
                    f"ranks against the LiDAR intensity on the training batches (diag/rank_corr "
                    f"{sum(recent) / window:+.2f} over the last {window} logs); L_AA copies the "
                    "inversion into the albedo (anchor the path: loss.anchor)")

    def _watch_discriminators(self, values: dict[str, float], window: int = 10) -> None:
        """Warn once per translation when a discriminator wins: its part of the D loss
        (``diag/d_adv/<translation>``), averaged over the last ``window`` logged steps, is
        below :data:`DISCRIMINATOR_WINS_BELOW` of an undecided discriminator's
        (``objective.undecided_d_adv``). The generator has stopped fooling it, the start of a
        GAN collapse (docs/lidar_path.md, "Where seed 1's crushed albedo comes from")."""
        undecided = getattr(self.objective, "undecided_d_adv", None)
        if not undecided:
            return
        for key, value in values.items():
            if not key.startswith("diag/d_adv/") or not math.isfinite(value):
                continue
            name = key.rsplit("/", 1)[1]
            recent = self._d_adv_parts.setdefault(name, [])
            recent.append(value)
            del recent[:-window]
            mean = sum(recent) / len(recent)
            if (len(recent) == window and mean < DISCRIMINATOR_WINS_BELOW * undecided
                    and name not in self._warned_winning):
                self._warned_winning.add(name)
                if self.logger is not None:
                    self.logger.write(
                        f"[{self.recipe}] step {self.step}: WARNING discriminator D_{name[0]} "
                        f"is winning against x_{name}: {key} {mean:.2f} over the last {window} "
                        f"logs, {mean / undecided:.0%} of an undecided discriminator's "
                        f"{undecided:.2f}; the generator no longer fools it, the start of a "
                        "collapse (seen: a crushed albedo); try another seed")

    def after_step(self, step: int) -> None:
        """Called after every completed iteration (a hook for subclasses and tests)."""

    # ================================================================ outputs
    def save_images(self, batch: dict[str, Any] | None = None) -> Path | None:
        """Write the PNG grid of ``batch`` (default: the last one) to ``images/``."""
        batch = batch if batch is not None else self._batch
        if batch is None or self.run_dir is None:
            return None
        was_training = self.model.training
        self.model.eval()
        try:
            with self._side_rng(), torch.no_grad():
                panels, masks = self.objective.visuals(self.model, batch)
            return save_grid(self.run_dir / "images" / f"step_{self.step:07d}.png", panels, masks)
        finally:
            self.model.train(was_training)

    def evaluate(self, split: str | None = None, log: bool = True,
                 progress: bool = False) -> dict[str, Any] | None:
        """Score the model on the test split with ``liet.eval`` (rank 0); log ``eval/*``.

        ``progress`` shows a progress bar of the test images (on stderr).

        The result of the current step is cached: a second call returns it.
        """
        result: dict[str, Any] | None = None
        if self.env.is_main and split is None and self._last_eval and self._last_eval[0] == self.step:
            result = self._last_eval[1]
        elif self.env.is_main:
            root, _ = resolve_data_roots(self.cfg.data)
            with self._side_rng():
                result = evaluate_model(self.model, root, split or self.cfg.data.test_split,
                                        device=self.env.device, progress=progress)
                warnings = (self._lidar_path_diagnostics(result, root, split)
                            + self._densifier_diagnostics(result, root, split))
            if log and self.logger is not None:
                figures = {f"eval/{k}": float(v) for k, v in result.items()
                           if isinstance(v, (int, float)) and not isinstance(v, bool)}
                self.logger.log(self.step, figures)
                whdr = {k: v for k, v in result.items() if k.split("/")[-1] == "whdr"
                        and not k.startswith("lidar_")}
                if whdr:
                    self.logger.write(f"[{self.recipe}] step {self.step}: test " + ", ".join(
                        f"{k} {v:.4f}" for k, v in whdr.items()))
                for warning in warnings:
                    self.logger.write(f"[{self.recipe}] step {self.step}: WARNING {warning}")
            if split is None:
                self._last_eval = (self.step, result)
        barrier(self.env)
        return result

    def _lidar_path_diagnostics(self, result: dict[str, Any], root: Path,
                                split: str | None) -> list[str]:
        """For a model with a LiDAR path (LIET): add its diagnostics to ``result`` and return
        the warnings (:mod:`liet.eval.lidar_path`); nothing for other models."""
        if not has_lidar_path(self.model):
            return []
        figures = lidar_path_diagnostics(self.model, root, split or self.cfg.data.test_split,
                                         device=self.env.device,
                                         aa_loss=getattr(self.objective, "aa_loss", None))
        result.update(figures)
        history = self._aa_history
        warnings = lidar_path_warnings(figures, history)
        aa = figures.get("lidar_path/aa")
        if isinstance(aa, float) and math.isfinite(aa) and (not history or history[-1][0] != self.step):
            history.append((self.step, aa))
        return warnings

    def _densifier_diagnostics(self, result: dict[str, Any], root: Path,
                               split: str | None) -> list[str]:
        """For a model with a densification module (IID-LI): add its figures to ``result``
        and return the warnings (:mod:`liet.eval.densifier`); nothing for other models."""
        if not has_densifier(self.model):
            return []
        holdout = getattr(getattr(self.objective, "cfg", None), "holdout", DEFAULT_HOLDOUT)
        figures = densifier_diagnostics(self.model, root, split or self.cfg.data.test_split,
                                        holdout=holdout, device=self.env.device)
        result.update(figures)
        return densifier_warnings(figures)

    def save_checkpoint(self) -> Path | None:
        """Write ``model.safetensors`` and ``resume.pt`` (rank 0; every rank must call it)."""
        assert self.run_dir is not None
        rng = gather_objects(self.env, capture_rng_state())
        self._tick()
        path: Path | None = None
        if self.env.is_main:
            ckpt = self.run_dir / CHECKPOINT_DIR
            save_model_atomic(self.model, ckpt / MODEL_FILE)
            epoch, position = self.sampler.position(self.step)
            state = {
                "recipe": self.recipe,
                "step": self.step,
                "train_seconds": None if self.train_seconds is None else round(self.train_seconds, 3),
                "epoch": epoch,
                "position": position,
                "world_size": self.env.world_size,
                "model_config": self.model.config,
                "model": {k: v.detach().cpu() for k, v in self.model.state_dict().items()},
                "optim_g": self.opt_g.state_dict(),
                "optim_d": self.opt_d.state_dict(),
                "sched_g": self.sched_g.state_dict(),
                "sched_d": self.sched_d.state_dict(),
                "rng": rng,
                "config": config_to_dict(self.cfg),
            }
            path = ckpt / RESUME_FILE
            save_resume_state(path, state)
            self.last_checkpoint = path
        barrier(self.env)
        return path

    @property
    def model_file(self) -> Path:
        """Where the latest weights are (``checkpoints/model.safetensors``)."""
        assert self.run_dir is not None
        return self.run_dir / CHECKPOINT_DIR / MODEL_FILE

    def check_sync(self) -> list[str]:
        """Each rank writes its parameter checksum; rank 0 raises if they differ."""
        assert self.run_dir is not None
        mine = parameter_checksum(self.model)
        (self.run_dir / f"param_checksum.rank{self.env.rank}.txt").write_text(mine + "\n")
        sums = [str(s) for s in gather_objects(self.env, mine)]
        if len(set(sums)) != 1:
            raise RuntimeError(f"parameters differ across ranks: {sums}")
        return sums

    def cleanup(self) -> None:
        """Close the logs and leave the process group."""
        if self.logger is not None:
            self.logger.close()
        destroy_distributed()


def _normalized(model_name: str, config: dict[str, Any]) -> dict[str, Any]:
    """A model config with every key (a checkpoint of an older version may lack new keys)."""
    config = {k: v for k, v in config.items() if k != "name"}
    try:
        return model_config(model_name, config).to_dict()
    except (TypeError, ValueError, KeyError):
        return config
