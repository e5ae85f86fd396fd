"""What the recipe scripts share besides the loop: the command line, the demo, a runner.

A recipe (``recipes/<name>.py``) is a :class:`GANRecipe`: a config class, a zoo model
and an objective, trained by a :class:`~liet.train.trainer.GANTrainer`; its ``main()``
parses the command line and calls :func:`run_recipe`. The command line is::

    python recipes/<name>.py [--config FILE.yaml] [--demo] [key=value ...]
    torchrun --nproc_per_node=N recipes/<name>.py [--config FILE.yaml] [key=value ...]

``--demo`` (what ``make demo`` runs): after training, evaluate the model on the test
split (``liet.eval.evaluate_model``), print the table next to the classic baselines
Retinex and Baseline-S, and write the decompositions of the test images into
``<run_dir>/decompositions/``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar, Protocol

import torch

from .config import ConfigError, load_config
from .data import resolve_data_roots
from .distributed import barrier
from .trainer import GANTrainer

__all__ = ["GANRecipe", "RecipeLike", "parse_recipe_args", "run_demo", "run_recipe",
           "write_decompositions"]

DEMO_BASELINES = ("retinex", "baseline_s")
#: The figures the demo prints (those present); demo/results.json has them all.
DEMO_COLUMNS = ("sampled/whdr", "sampled/f_score", "all/whdr", "all/f_score",
                "all/whdr_shadow_edge", "shadow_leakage", "si_mse_albedo", "whdr", "f_score")


class RecipeLike(Protocol):
    trainer: GANTrainer

    def setup(self) -> None: ...
    def train(self) -> None: ...
    def save_checkpoint(self) -> None: ...
    def cleanup(self) -> None: ...


def parse_recipe_args(config_cls: type, argv: list[str] | None, prog: str,
                      description: str = "") -> tuple[Any, argparse.Namespace]:
    """Parse ``[--config FILE] [--demo] [key=value ...]`` into a typed config.

    Raises:
        SystemExit: (status 2, message naming the key) on config errors, as argparse does.
    """
    parser = argparse.ArgumentParser(
        prog=prog, description=description,
        epilog="Overrides are dotted keys, e.g. iters=10 loss.aa=0 model.dim=16 data.crop=128.")
    parser.add_argument("--config", type=Path, default=None,
                        help="YAML config (default: the built-in paper settings)")
    parser.add_argument("--demo", action="store_true",
                        help="after training: evaluate, compare with Retinex / Baseline-S and "
                             "write the test decompositions into the run directory")
    parser.add_argument("overrides", nargs="*", metavar="key=value")
    args = parser.parse_args(argv)
    try:
        cfg = load_config(config_cls, args.config, args.overrides)
    except ConfigError as e:
        parser.error(str(e))
    return cfg, args


def write_decompositions(model: torch.nn.Module, root: Path, split: str, out: Path,
                         device: torch.device) -> list[str]:
    """Decompose every image of ``split`` and write ``<name>_{input,albedo,shade}.png``."""
    from liet.data import PairedDataset, write_image

    data = PairedDataset(root, split, ground_truth=False)
    out.mkdir(parents=True, exist_ok=True)
    names = []
    for i in range(len(data)):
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
    import liet

    cfg, env = trainer.cfg, trainer.env
    result = trainer.evaluate(log=True)
    results: dict[str, Any] = {}
    if env.is_main and trainer.run_dir is not None:
        from liet.eval import evaluate_model, format_table, write_json

        root, _ = resolve_data_roots(cfg.data)
        split = cfg.data.test_split
        results[trainer.recipe] = result or {}
        for name in baselines:
            if name in liet.list_models():
                results[name] = evaluate_model(liet.create_model(name), root, split)
        demo_dir = trainer.run_dir / "demo"
        demo_dir.mkdir(parents=True, exist_ok=True)
        write_json(results, demo_dir / "results.json")
        (demo_dir / "results.txt").write_text(format_table(results) + "\n")
        present = [c for c in DEMO_COLUMNS if any(c in r for r in results.values())]
        table = format_table(results, present or None)
        names = write_decompositions(trainer.model, root, split, trainer.run_dir / "decompositions",
                                     env.device)
        print(f"\nTest split of {root} ({split}), {trainer.recipe} after {trainer.step} "
              f"iterations:\n{table}\n")
        print(f"all figures: {demo_dir / 'results.json'}")
        print(f"decompositions of {len(names)} test images: {trainer.run_dir / 'decompositions'}")
        print(f"model: {trainer.model_file}  (liet.load_model(path))")
    barrier(env)
    return results


def run_recipe(recipe: RecipeLike, args: argparse.Namespace) -> int:
    """setup -> train -> (demo) -> (sync check) -> cleanup; returns the exit status."""
    try:
        recipe.setup()
        recipe.train()
        if getattr(args, "demo", False):
            run_demo(recipe.trainer)
        if recipe.trainer.cfg.check_sync:
            recipe.trainer.check_sync()
    finally:
        recipe.cleanup()
    return 0


class GANRecipe:
    """One zoo model trained with one objective by a :class:`GANTrainer` (a :class:`RecipeLike`).

    Subclasses name the parts; everything else is shared::

        class USI3DRecipe(GANRecipe):
            name = model_name = "usi3d"
            config_class = USI3DRecipeConfig        # a TrainConfig with a ``loss`` section
            objective = USI3DObjective              # built from ``cfg.loss``
            description = "Train USI3D (image only)."

        sys.exit(USI3DRecipe.main())                # python recipes/usi3d.py [...]

    Override :meth:`setup` to check things before anything is built or written (and
    call ``super().setup()``).
    """

    name: ClassVar[str]
    model_name: ClassVar[str]
    config_class: ClassVar[type]
    objective: ClassVar[Callable[[Any], Any]]
    description: ClassVar[str] = ""

    def __init__(self, cfg: Any) -> None:
        self.cfg = cfg
        self.trainer = GANTrainer(cfg, recipe=self.name, model_name=self.model_name,
                                  make_objective=type(self).objective)

    def setup(self) -> None:
        self.trainer.setup()

    def train(self) -> None:
        self.trainer.train()

    def save_checkpoint(self) -> None:
        self.trainer.save_checkpoint()

    def cleanup(self) -> None:
        self.trainer.cleanup()

    @classmethod
    def main(cls, argv: list[str] | None = None) -> int:
        """Parse ``[--config FILE] [--demo] [key=value ...]``, train; the exit status."""
        cfg, args = parse_recipe_args(cls.config_class, argv, prog=f"recipes/{cls.name}.py",
                                      description=cls.description)
        return run_recipe(cls(cfg), args)
