"""The study's scores: every finished run, the classic baselines and the LiDAR itself,
scored once on the test split and cached (used by ``benchmarks/reproduce.py``).

- A run is scored on the test split of the dataset of its mode (a LiDAR-free run: of the
  mode it was trained on) with :func:`liet.eval.evaluate_model`, plus, for a model with a
  LiDAR path (LIET), :func:`liet.eval.lidar_path.lidar_path_diagnostics` (``lidar_path/*``).
  Cached in ``<run>/eval_test.json`` with a stamp (the dataset's test-split digests and
  the checkpoint's size and modification time): a rerun scores only what changed. A cache
  written before the densifier figures existed gets them added (nothing else rescored).
- The baselines ignore the LiDAR, and the test images, ground truth and judgments are the
  same in every mode (only ``lidar/`` differs; :func:`scene_digest` checks it): they are
  scored once per distinct set of test scenes, in ``<out>/baselines/<name>.json``.
- ``lidar_fill`` (the intensity, each pixel from its nearest return, as a gray albedo) is
  scored per mode, in ``<out>/baselines/lidar_fill-<mode>.json``.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from benchmarks._study_runs import Run, read_done

__all__ = [
    "BASELINES",
    "checkpoint_of",
    "lidar_digest",
    "scene_digest",
    "score_baselines",
    "score_lidar_fill",
    "score_runs",
]

#: The classic baselines (registered models; none uses the LiDAR).
BASELINES = ("retinex", "color_retinex", "baseline_r", "baseline_s")


def _test_names(root: Path, split: str = "test") -> list[str]:
    path = root / "splits" / f"{split}.txt"
    if path.is_file():
        return path.read_text().split()
    return sorted(p.stem for p in (root / "image").glob("*.png"))


def _digest(root: Path, folders: Sequence[str], extra: Sequence[Path] = (),
            split: str = "test") -> str:
    h = hashlib.sha1()
    for name in _test_names(root, split):
        for folder in folders:
            for path in sorted((root / folder).glob(f"{name}.*")):
                h.update(f"{folder}/{path.name}".encode())
                h.update(path.read_bytes())
    for path in extra:
        if path.is_file():
            h.update(path.name.encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def scene_digest(root: Path, split: str = "test") -> str:
    """Digest of what every sensor mode shares on ``split``: images, ground truth
    (albedo, shade, shadow) and judgments."""
    judgments = sorted((root / "judgments").glob("*.csv")) if (root / "judgments").is_dir() else []
    return _digest(root, ("image", "albedo", "shade", "shadow"), judgments, split)


def lidar_digest(root: Path, split: str = "test") -> str:
    """Digest of what a sensor mode adds on ``split``: ``lidar/`` and ``mask/``."""
    return _digest(root, ("lidar", "mask"), (), split)


def checkpoint_of(run_dir: Path) -> Path:
    """The run's ``model.safetensors`` (``FileNotFoundError`` naming the folder)."""
    for cand in (run_dir / "checkpoints" / "model.safetensors", run_dir / "model.safetensors",
                 *sorted(run_dir.glob("**/model.safetensors"))):
        if cand.is_file():
            return cand
    raise FileNotFoundError(f"no model.safetensors under {run_dir}")


def _cached(path: Path, stamp: dict) -> dict | None:
    if not path.is_file():
        return None
    try:
        cached = json.loads(path.read_text())
    except json.JSONDecodeError:
        return None
    return cached["results"] if cached.get("stamp") == json.loads(json.dumps(stamp)) else None


def _store(path: Path, stamp: dict, results: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"stamp": stamp, "results": results}, default=str))


def score_model(model: Any, root: Path, device: str = "cpu") -> dict[str, Any]:
    """:func:`liet.eval.evaluate_model` on the test split, plus the LiDAR-path diagnostics
    (``lidar_path/*``, without the per-mode ``lidar_fill/*``) for a model with a LiDAR path
    and the densifier's (``densifier/*``, :mod:`liet.eval.densifier`) for one with a
    densification module."""
    import liet.eval
    from liet.eval.densifier import densifier_diagnostics, has_densifier
    from liet.eval.lidar_path import has_lidar_path, lidar_path_diagnostics

    t0 = time.perf_counter()
    results = dict(liet.eval.evaluate_model(model, root, split="test", device=device))
    if has_lidar_path(model):
        results.update(lidar_path_diagnostics(model, root, "test", device=device, fill=False))
    if has_densifier(model):
        results.update(densifier_diagnostics(model, root, "test", device=device))
    results["eval_seconds"] = round(time.perf_counter() - t0, 1)
    return results


def _has_densifier(method: str) -> bool:
    """Whether the registered training ``method``'s model has a densification module."""
    from liet.models import MODELS
    from liet.train.methods import get_method

    return bool(MODELS.options(get_method(method).model).arch.densifier)


def score_runs(runs: Sequence[Run], roots: Mapping[str, Path], digests: Mapping[str, dict],
               device: str = "cpu") -> dict[str, dict]:
    """Scores of the finished ``runs`` by :attr:`Run.key` (cached; module docstring),
    each with the run's ``DONE`` record under ``"train"``."""
    import liet

    out: dict[str, dict] = {}
    for run in runs:
        done = read_done(run.run_dir)
        if done is None:
            continue
        root = roots[run.data_mode]
        ckpt = checkpoint_of(run.run_dir)
        st = ckpt.stat()
        stamp = {"data": digests[run.data_mode], "checkpoint": [st.st_size, st.st_mtime_ns]}
        cache = run.run_dir / "eval_test.json"
        results = _cached(cache, stamp)
        if results is None:
            results = score_model(liet.load_model(ckpt), root, device)
            _store(cache, stamp, results)
            print(f"[score] {run.key}: {_brief(results)}", flush=True)
        elif "densifier/mae" not in results and _has_densifier(run.entry.method):
            # scored before the densifier figures existed: add them, keep the rest
            from liet.eval.densifier import densifier_diagnostics

            results = {**results, **densifier_diagnostics(liet.load_model(ckpt), root, "test",
                                                          device=device)}
            _store(cache, stamp, results)
            print(f"[score] {run.key}: densifier figures added", flush=True)
        out[run.key] = {**results, "train": done}
    return out


def score_baselines(out: Path, roots: Mapping[str, Path], digests: Mapping[str, dict],
                    names: Sequence[str] = BASELINES, device: str = "cpu") -> dict[str, dict]:
    """``{mode: {baseline: scores}}``: each baseline scored once per distinct set of test
    scenes (the same in every mode unless the datasets differ) and shown for every mode."""
    import liet

    by_scenes: dict[str, dict[str, dict]] = {}
    result: dict[str, dict[str, dict]] = {}
    for mode, root in roots.items():
        scenes = digests[mode]["scenes"]
        if scenes not in by_scenes:
            by_scenes[scenes] = {}
            for name in names:
                cache = out / "baselines" / f"{name}-{scenes}.json"
                stamp = {"scenes": scenes}
                r = _cached(cache, stamp)
                if r is None:
                    r = score_model(liet.create_model(name), root, device)
                    r["scored_on"] = mode
                    _store(cache, stamp, r)
                    print(f"[score] {name} (on the {mode} dataset): {_brief(r)}", flush=True)
                by_scenes[scenes][name] = r
        result[mode] = by_scenes[scenes]
    return result


def score_lidar_fill(out: Path, roots: Mapping[str, Path], digests: Mapping[str, dict],
                     device: str = "cpu") -> dict[str, dict]:
    """``{mode: scores}`` of the LiDAR intensity itself as the albedo (nearest-return fill)."""
    import liet.eval
    from liet.eval.lidar_path import LidarFillAlbedo

    result = {}
    for mode, root in roots.items():
        stamp = dict(digests[mode])
        cache = out / "baselines" / f"lidar_fill-{mode}.json"
        r = _cached(cache, stamp)
        if r is None:
            t0 = time.perf_counter()
            r = dict(liet.eval.evaluate_model(LidarFillAlbedo(), root, split="test",
                                              device=device))
            r["eval_seconds"] = round(time.perf_counter() - t0, 1)
            _store(cache, stamp, r)
            print(f"[score] lidar_fill ({mode}): {_brief(r)}", flush=True)
        result[mode] = r
    return result


def _brief(r: Mapping[str, Any]) -> str:
    def g(key: str) -> float:
        v = r.get(key)
        return float("nan") if not isinstance(v, (int, float)) else float(v)

    return (f"WHDR balanced {g('balanced/whdr'):.4f}, all {g('all/whdr'):.4f}, shadow-edge "
            f"{g('balanced/whdr_shadow_edge'):.4f}, leakage {g('shadow_leakage'):.3f}")
