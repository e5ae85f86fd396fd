"""What the zoo holds, for ``liet ls``: models, parts, training methods and their presets.

Methods and presets come from the registry of :mod:`liet.train.methods` (each method names
its presets); a config in ``recipes/configs/`` that no method names is listed apart.

Example:
    >>> from liet.inference.listing import model_info
    >>> info = model_info("liet")
    >>> info.learned, info.needs_lidar, info.parameters > 0
    (True, False, True)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from liet.models import MODELS
from liet.train.methods import get_method, list_methods, recipes_dir

__all__ = ["ModelInfo", "RecipeInfo", "model_info", "recipes_dir", "list_recipes", "format_listing"]


@dataclass
class ModelInfo:
    """One registered model at its default config.

    Attributes:
        name: registry name.
        parameters: number of (unique) parameters; 0 for the classic baselines.
        learned: whether it has parameters to train.
        needs_lidar: whether inference needs a LiDAR map.
        summary: first line of the builder's docstring.
        error: why it could not be built (None when fine).
    """

    name: str
    parameters: int = 0
    learned: bool = False
    needs_lidar: bool = False
    summary: str = ""
    error: str | None = None


@dataclass
class RecipeInfo:
    """A training method and its presets (or the configs no method names).

    Attributes:
        path: ``recipes/<name>.py`` (it may not exist: ``python -m liet.train <name>`` runs
            any method), or the configs folder for the configs no method names.
        summary: the method's description ("" for the configs folder).
        presets: (config file, first comment line = its launch command) pairs.
        method: the method's name (``None`` for the configs folder).
    """

    path: Path
    summary: str
    presets: list[tuple[Path, str]]
    method: str | None = None


def _first_line(text: str | None) -> str:
    for line in (text or "").strip().splitlines():
        if line.strip():
            return line.strip()
    return ""


def model_info(name: str) -> ModelInfo:
    """Build model ``name`` at its default config on the meta device (no memory, fast)
    and describe it; a model that cannot be built on meta is built on the CPU."""
    info = ModelInfo(name=name, summary=_first_line(MODELS.get(name).__doc__))
    try:
        try:
            with torch.device("meta"):
                model = MODELS.build(name)
        except Exception:  # some builders may not support the meta device
            model = MODELS.build(name)
    except Exception as e:  # report, do not crash the listing
        info.error = f"{type(e).__name__}: {e}"
        return info
    info.parameters = sum(p.numel() for p in model.parameters())
    info.learned = info.parameters > 0
    info.needs_lidar = bool(getattr(model, "needs_lidar", False))
    return info


def _first_comment(path: Path) -> str:
    try:
        with path.open(encoding="utf-8") as f:
            for line in f:
                s = line.strip()
                if s.startswith("#"):
                    return s.lstrip("#").strip()
                if s:
                    return ""
    except (OSError, UnicodeDecodeError):
        pass
    return ""


def list_recipes(folder: Path | None = None) -> list[RecipeInfo]:
    """The registered methods (sorted) with the presets each names that exist in
    ``folder/configs`` (default: the repository's ``recipes/``), then the configs there
    that no method names (under ``configs/``)."""
    folder = recipes_dir() if folder is None else folder
    if folder is None or not folder.is_dir():
        return []
    configs_dir = folder / "configs"
    out, named = [], set()
    for name in list_methods():
        method = get_method(name)
        presets = [configs_dir / f for f in method.presets.values() if (configs_dir / f).is_file()]
        named.update(presets)
        out.append(RecipeInfo(folder / f"{name}.py", method.description,
                              [(p, _first_comment(p)) for p in presets], method=name))
    others = sorted(c for c in configs_dir.glob("*.yaml") if c not in named) if configs_dir.is_dir() else []
    if others:
        out.append(RecipeInfo(configs_dir, "", [(c, _first_comment(c)) for c in others]))
    return out


def format_listing(models: list[ModelInfo], parts: dict[str, list[str]],
                   recipes: list[RecipeInfo], recipes_root: Path | None) -> str:
    """The text ``liet ls`` prints."""
    width = max([len(m.name) for m in models] + [4])
    lines = ["models (parameters at the default config):",
             f"  {'name':<{width}}  {'parameters':>12}  {'LiDAR':<5}  description"]
    for m in models:
        count = "?" if m.error else (f"{m.parameters:,}" if m.learned else "-")
        lidar = "yes" if m.needs_lidar else ""
        text = f"cannot build: {m.error}" if m.error else m.summary.replace("``", "")
        lines.append(f"  {m.name:<{width}}  {count:>12}  {lidar:<5}  {text}".rstrip())
    lines.append("parts:")
    for kind, names in parts.items():
        lines.append(f"  {kind + ':':<15} {', '.join(names) if names else '(none)'}")
    if recipes_root is None:
        lines.append("recipes: (no recipes/ folder next to the package)")
    elif not recipes:
        lines.append(f"recipes ({recipes_root}): (none)")
    else:
        lines.append(f"recipes ({recipes_root}):")
        labels = [r.path.name + "/" if r.method is None else
                  r.path.name if r.path.is_file() else f"python -m liet.train {r.method}"
                  for r in recipes]
        rwidth = max(len(label) for label in labels)
        for r, label in zip(recipes, labels):
            lines.append(f"  {label:<{rwidth}}  {r.summary}".rstrip())
            for cfg, cmd in r.presets:
                lines.append(f"    {cfg.relative_to(recipes_root)}" + (f"  $ {cmd}" if cmd else ""))
    return "\n".join(lines)
