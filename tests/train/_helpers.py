"""Shared by tests/train, tests/recipes and others: a tiny dataset, a random batch, tiny runs."""

from __future__ import annotations

from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[2]
RECIPES = REPO / "recipes"
CONFIGS = RECIPES / "configs"

#: create_model overrides for fast tests (style codes need >= 2 channels for the KL term).
TINY_MODEL = {"dim": 8, "style_dim": 4, "mlp_dim": 16, "n_layer": 3, "n_res": 1,
              "dis_dim": 8, "densifier_width": 8}

_DATASET: Path | None = None


def random_batch(b: int = 2, size: int = 64) -> dict[str, torch.Tensor]:
    """A seeded random training batch: image, sparse LiDAR (30 % observed) and its mask,
    and the two unpaired domain images; each ``(b, C, size, size)`` in [0, 1]."""
    g = torch.Generator().manual_seed(0)
    mask = (torch.rand(b, 1, size, size, generator=g) < 0.3).float()
    return {
        "image": torch.rand(b, 3, size, size, generator=g),
        "lidar": torch.rand(b, 1, size, size, generator=g) * mask,
        "mask": mask,
        "domain_albedo": torch.rand(b, 3, size, size, generator=g),
        "domain_shade": torch.rand(b, 3, size, size, generator=g),
    }


def tiny_dataset(tmp_path_factory) -> Path:
    """A tiny synthetic dataset (4 train, 2 test scenes of 64 x 80), generated once per session."""
    global _DATASET
    if _DATASET is None:
        from liet.data import ensure_synthetic_dataset

        root = tmp_path_factory.mktemp("tiny_synthetic") / "data"
        _DATASET = ensure_synthetic_dataset(root, n_train=4, n_test=2, n_domain=4, height=64,
                                            width=80, progress=False)
    return _DATASET


def tiny_overrides(data_root: Path, run_dir: Path | None, iters: int = 2, **extra: object) -> list[str]:
    """Command-line overrides of a tiny CPU run."""
    over = {
        "iters": iters, "device": "cpu", "threads": 1, "progress": False, "log_every": 1,
        "image_every": 0, "eval_every": 0, "save_every": iters,
        "run_dir": None if run_dir is None else str(run_dir),
        "data.root": str(data_root), "data.crop": 64,
        **{f"model.{k}": v for k, v in TINY_MODEL.items()},
        **extra,
    }
    return [f"{k}={'null' if v is None else str(v).lower() if isinstance(v, bool) else v}"
            for k, v in over.items()]


def train_tiny_liet(data_root: Path, run_dir: Path, monkeypatch) -> tuple[list[dict], list[str], object]:
    """Ten logged iterations of a tiny LIET run (no checkpoints, no evaluations): its
    ``log.jsonl`` records, the lines its logger wrote (warnings included), the trainer."""
    import json

    from liet.train import GANTrainer, get_method

    cfg = get_method("liet").load_config(overrides=[
        "iters=10", "device=cpu", "threads=1", "progress=false", "log_every=1", "image_every=0",
        "eval_every=0", "save_every=0", f"run_dir={run_dir}", f"data.root={data_root}",
        "data.crop=64", "loss.vgg=0", *[f"model.{k}={v}" for k, v in TINY_MODEL.items()]])
    lines: list[str] = []
    trainer = GANTrainer(cfg, get_method("liet"))
    trainer.setup()
    monkeypatch.setattr(trainer.logger, "write", lines.append)
    try:
        trainer.train()
    finally:
        trainer.cleanup()
    records = [json.loads(x) for x in (run_dir / "log.jsonl").read_text().splitlines()]
    return records, lines, trainer


def train_tiny(method: str, overrides: list[str], run_dir: Path) -> list[dict]:
    """Train ``method`` with the config ``overrides`` (whose ``run_dir`` is ``run_dir``) in
    this process, then return the records of the run's ``log.jsonl``."""
    import json

    from liet.train import GANTrainer, get_method

    trainer = GANTrainer(get_method(method).load_config(overrides=overrides), get_method(method))
    trainer.setup()
    try:
        trainer.train()
    finally:
        trainer.cleanup()
    return [json.loads(x) for x in (run_dir / "log.jsonl").read_text().splitlines()]
