"""The recipe machinery: the command line, the demo and the runner of any registered method.

Every method of :mod:`liet.train.methods` is trained the same way::

    python recipes/<name>.py [--config FILE.yaml] [--demo] [key=value ...]
    python -m liet.train <name> [--config FILE.yaml] [--demo] [key=value ...]
    torchrun --nproc_per_node=N recipes/<name>.py [--config FILE.yaml] [key=value ...]

:func:`main` parses that, loads the method's typed config, and runs a :class:`GANRecipe`
(setup -> train -> demo -> cleanup). What the user can get wrong (a config key, the data
folder, the resume file, the VGG weights, the device) is reported as one line naming the
key or the file, with exit status 2, before a run folder is made. SIGINT / SIGTERM during
training save a checkpoint of the current step, print the command that resumes it, and
exit with 130 / 143.

``--demo`` (what ``make demo`` runs): after training, evaluate the model on the test
split (``liet.eval.evaluate_model``), print the table next to the classic baselines
Retinex and Baseline-S, and write the decompositions of the test images into
``<run_dir>/decompositions/``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from liet.data import DatasetError, PairedDataset, write_image
from liet.eval import evaluate_model, format_table, write_json
from liet.models import create_model, list_models

from .config import ConfigError
from .data import resolve_data_roots
from .distributed import barrier
from .methods import Method, get_method, list_methods
from .objectives import VGGWeightsError
from .trainer import GANTrainer, TrainingInterrupted

__all__ = ["GANRecipe", "build_parser", "main", "parse_recipe_args", "run_demo", "run_recipe",
           "write_decompositions"]

DEMO_BASELINES = ("retinex", "baseline_s")
#: The figures the demo prints (those present); demo/results.json has them all.
DEMO_COLUMNS = ("balanced/whdr", "balanced/f_score", "all/whdr", "all/f_score",
                "all/whdr_shadow_edge", "shadow_leakage", "si_mse_albedo", "whdr", "f_score")

#: What a user gets wrong: reported as one line (exit status 2), no traceback.
USER_ERRORS = (ConfigError, DatasetError, VGGWeightsError)


def prog_name(method: Method) -> str:
    """How the method's command is shown: ``recipes/<name>.py`` or ``python -m liet.train <name>``."""
    return f"recipes/{method.name}.py" if method.script is not None else \
        f"python -m liet.train {method.name}"


def build_parser(method: Method) -> argparse.ArgumentParser:
    """``[--config FILE] [--demo] [key=value ...]`` with the method's own examples."""
    presets = ", ".join(f"{role}: recipes/configs/{file}" for role, file in method.presets.items())
    epilog = f"Overrides are dotted keys, e.g. {' '.join(method.examples)}."
    if presets:
        epilog += f" Presets ({presets})."
    parser = argparse.ArgumentParser(prog=prog_name(method), description=method.description,
                                     epilog=epilog)
    parser.add_argument("--config", type=Path, default=None,
                        help="YAML config (default: the built-in paper settings)")
    parser.add_argument("--demo", action="store_true",
                        help="after training: evaluate, compare with Retinex / Baseline-S and "
                             "write the test decompositions into the run directory")
    parser.add_argument("overrides", nargs="*", metavar="key=value")
    return parser


def parse_recipe_args(method: Method, argv: list[str] | None) -> tuple[Any, argparse.Namespace]:
    """Parse the command line into the method's typed config.

    Raises:
        ConfigError: naming the key (unknown, duplicate, wrong type, bad value).
        SystemExit: on a malformed command line (argparse's usage error, status 2).
    """
    args = build_parser(method).parse_args(argv)
    return method.load_config(args.config, args.overrides), args


def write_decompositions(model: torch.nn.Module, root: Path, split: str, out: Path,
                         device: torch.device, progress: bool = False) -> list[str]:
    """Decompose every image of ``split`` and write ``<name>_{input,albedo,shade}.png``
    (``progress``: a progress bar on stderr)."""
    data = PairedDataset(root, split, ground_truth=False)
    out.mkdir(parents=True, exist_ok=True)
    names = []
    for i in tqdm(range(len(data)), desc="decompose", unit="image", disable=not progress,
                  file=sys.stderr):
        item = data[i]
        image = item["image"][None].to(device)
        lidar, mask = item["lidar"][None].to(device), item["mask"][None].to(device)
        albedo, shade = model.decompose(image, lidar, mask)
        for key, t in (("input", image), ("albedo", albedo), ("shade", shade)):
            write_image(out / f"{item['name']}_{key}.png", t[0].float().cpu().permute(1, 2, 0).numpy())
        names.append(item["name"])
    return names


def run_demo(trainer: GANTrainer, baselines: tuple[str, ...] = DEMO_BASELINES) -> dict[str, Any]:
    """Evaluate the trained model and the baselines on the test split; write decompositions.

    Call on every rank (the evaluation synchronises); rank 0 does the work and prints.
    """
    cfg, env = trainer.cfg, trainer.env
    result = trainer.evaluate(log=True, progress=cfg.progress)
    results: dict[str, Any] = {}
    if env.is_main and trainer.run_dir is not None:
        root, _ = resolve_data_roots(cfg.data)
        split = cfg.data.test_split
        results[trainer.recipe] = result or {}
        for name in baselines:
            if name in list_models():
                results[name] = evaluate_model(create_model(name), root, split,
                                               progress=cfg.progress)
        demo_dir = trainer.run_dir / "demo"
        demo_dir.mkdir(parents=True, exist_ok=True)
        write_json(results, demo_dir / "results.json")
        (demo_dir / "results.txt").write_text(format_table(results) + "\n")
        present = [c for c in DEMO_COLUMNS if any(c in r for r in results.values())]
        table = format_table(results, present or None)
        names = write_decompositions(trainer.model, root, split, trainer.run_dir / "decompositions",
                                     env.device, progress=cfg.progress)
        print(f"\nTest split of {root} ({split}), {trainer.recipe} after {trainer.step} "
              f"iterations:\n{table}\n")
        print(f"all figures: {demo_dir / 'results.json'}")
        print(f"decompositions of {len(names)} test images: {trainer.run_dir / 'decompositions'}")
        print(f"model: {trainer.model_file}  (liet.load_model(path))")
    barrier(env)
    return results


class GANRecipe:
    """One registered method trained by a :class:`GANTrainer`: setup / train /
    save_checkpoint / cleanup (the recipe interface; :func:`run_recipe` drives it)."""

    def __init__(self, method: Method, cfg: Any, demo: bool = False) -> None:
        self.method, self.cfg, self.demo = method, cfg, demo
        self.trainer = GANTrainer(cfg, method)

    def setup(self) -> None:
        # the demo scores the test split: check it up front like everything else
        self.trainer.setup(evaluates=self.demo or self.cfg.eval_every > 0)

    def train(self) -> None:
        self.trainer.train()

    def save_checkpoint(self) -> None:
        self.trainer.save_checkpoint()

    def cleanup(self) -> None:
        self.trainer.cleanup()


def run_recipe(method: Method, cfg: Any, demo: bool = False) -> int:
    """setup -> train -> (demo) -> (sync check) -> cleanup; returns the exit status."""
    recipe = GANRecipe(method, cfg, demo)
    try:
        recipe.setup()
        recipe.train()
        if demo:
            run_demo(recipe.trainer)
        if cfg.check_sync:
            recipe.trainer.check_sync()
    finally:
        recipe.cleanup()
    return 0


def _is_main_process() -> bool:
    return int(os.environ.get("RANK", "0")) == 0


def main(method: str | Method, argv: list[str] | None = None) -> int:
    """Train ``method`` from the command line ``argv``; the exit status.

    0: done; 2: a user error (one line on stderr naming the key or file, nothing written);
    130 / 143: stopped by SIGINT / SIGTERM after saving a checkpoint (the resume command is
    printed).
    """
    if isinstance(method, str):
        try:
            method = get_method(method)
        except KeyError as e:
            print(f"liet.train: error: {e.args[0]} (methods: {', '.join(list_methods())})",
                  file=sys.stderr)
            return 2
    prog = prog_name(method)
    try:
        cfg, args = parse_recipe_args(method, argv)
        return run_recipe(method, cfg, demo=args.demo)
    except USER_ERRORS as e:
        message = " ".join(str(e).split())  # one line
        print(f"{prog}: error: {message}", file=sys.stderr)
        return 2
    except TrainingInterrupted as e:
        if _is_main_process():
            print(f"{prog}: {e}", file=sys.stderr)
            if e.resume:
                print(f"resume with: {e.resume}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:  # outside the training loop (setup, data generation, demo)
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
