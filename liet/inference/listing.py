"""What the zoo holds, for ``liet ls``: models, parts, recipes and their presets.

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
    """A training recipe script and its presets.

    Attributes:
        path: ``recipes/<name>.py``.
        summary: first line of its module docstring ("" if none).
        presets: (config file, first comment line = its launch command) pairs.
    """

    path: Path
    summary: str
    presets: list[tuple[Path, str]]


def _first_line(text: str | None) -> str:
    for line in (text or "").strip().splitlines():
        if line.strip():
            return line.strip()
    return ""


def model_info(name: str) -> ModelInfo:
    """Build model ``name`` at its default config on the meta device (no memory, fast)
    and describe it; a model that cannot be built on meta is built on the CPU."""
    from liet.models import MODELS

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


def recipes_dir() -> Path | None:
    """The repository's ``recipes/`` folder next to the package (None when installed
    without it, e.g. from a wheel)."""
    import liet

    path = Path(liet.__file__).resolve().parents[1] / "recipes"
    return path if path.is_dir() else None


def _module_docstring(path: Path) -> str:
    import ast

    try:
        return _first_line(ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))))
    except (OSError, SyntaxError, UnicodeDecodeError, ValueError):
        return ""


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


def _owner(config: Path, command: str, scripts: list[Path]) -> Path | None:
    words = {w.replace("\\", "/").rsplit("/", 1)[-1] for w in command.split()}
    for script in scripts:  # the launch command runs the script ...
        if script.name in words:
            return script
    named = [s for s in scripts if config.stem.startswith(s.stem)]  # ... or the name says so
    return max(named, key=lambda s: len(s.stem)) if named else None


def list_recipes(folder: Path | None = None) -> list[RecipeInfo]:
    """``recipes/*.py`` (sorted) with their ``recipes/configs/*.yaml`` presets.

    A preset belongs to the recipe its launch command (first comment line) runs, else to
    the recipe its file name starts with; the others are listed under ``configs/``.
    """
    folder = recipes_dir() if folder is None else folder
    if folder is None or not folder.is_dir():
        return []
    scripts = sorted(p for p in folder.glob("*.py") if not p.name.startswith("_"))
    configs_dir = folder / "configs"
    configs = sorted(configs_dir.glob("*.yaml")) if configs_dir.is_dir() else []
    by_script: dict[Path | None, list[tuple[Path, str]]] = {}
    for c in configs:
        cmd = _first_comment(c)
        by_script.setdefault(_owner(c, cmd, scripts), []).append((c, cmd))
    out = [RecipeInfo(s, _module_docstring(s), by_script.get(s, [])) for s in scripts]
    if by_script.get(None):
        out.append(RecipeInfo(configs_dir, "", by_script[None]))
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
        labels = [r.path.name + ("/" if r.path.is_dir() else "") for r in recipes]
        rwidth = max(len(label) for label in labels)
        for r, label in zip(recipes, labels):
            lines.append(f"  {label:<{rwidth}}  {r.summary}".rstrip())
            for cfg, cmd in r.presets:
                lines.append(f"    {cfg.relative_to(recipes_root)}" + (f"  $ {cmd}" if cmd else ""))
    return "\n".join(lines)
