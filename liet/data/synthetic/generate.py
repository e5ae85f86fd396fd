"""Writing the synthetic dataset to disk, and the shared on-disk cache every recipe uses.

Layout written (the paired layout of docs/data.md)::

    <root>/image|albedo|shade/<name>.png  8-bit, gamma 2.2: stored = round(255 * x ** (1 / 2.2))
    <root>/lidar/<name>.png               16-bit LiDAR values (value / 65535) of the sensor
                                          mode (ideal, reflectivity, intensity), 0 = none
    <root>/mask/<name>.png                255 = LiDAR return
    <root>/shadow/<name>.png              255 = cast shadow
    <root>/splits/train.txt, test.txt
    <root>/judgments/all.csv              natural judgments on the test images (E-heavy)
    <root>/judgments/balanced.csv         class-balanced subset (a third E)
    <root>/judgments/shadow.csv           the shadow-straddling pairs (all E; also in all.csv)
    <root>/domains/albedo/*.png           unpaired albedo samples (other scenes)
    <root>/domains/shade/*.png            unpaired shade samples (yet other scenes)
    <root>/VERSION.json                   generator version, parameters (LiDAR mode
                                          included), the LiDAR model, statistics

Scene ``k`` of a stream (train, test, albedo domain, shade domain) is drawn from
``SeedSequence([seed, stream, k])``, so a scene does not depend on how many are generated
nor on the number of worker processes; the LiDAR mode changes ``lidar/`` only.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import multiprocessing as mp
import os
import shutil
import sys
import time
import uuid
from collections.abc import Iterator
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from liet.data.errors import DatasetError
from liet.data.io import write_image, write_lidar, write_mask
from liet.data.synthetic.annotate import Judgment, sample_judgments
from liet.data.synthetic.render import Render, render_scene
from liet.data.synthetic.scene import sample_scene
from liet.data.synthetic.sensor import DEFAULT_LIDAR_MODE, LidarConfig, check_lidar_mode

__all__ = [
    "GAMMA",
    "GENERATOR_VERSION",
    "STAMP_FILE",
    "SyntheticConfig",
    "default_dataset_root",
    "encode_gamma",
    "ensure_synthetic_dataset",
    "generate_synthetic_dataset",
    "read_stamp",
    "render_synthetic_scene",
]

#: Bump when the generator's output changes; an older cache is then regenerated.
#: 2: LiDAR sensor modes on the measured 905 nm table, judgments/balanced.csv.
GENERATOR_VERSION = 2
#: The stamp file written last into a complete dataset.
STAMP_FILE = "VERSION.json"
#: The pure power law of the stored files.
GAMMA = 2.2
_GENERATOR = "liet.data.synthetic"
_STREAMS = {"train": 0, "test": 1, "albedo": 2, "shade": 3}
_JUDGMENT_HEADER = "FileName,Ax,Ay,Bx,By,darker,weight\n"


@dataclass(frozen=True)
class SyntheticConfig:
    """The parameters of a synthetic dataset (all part of its version stamp).

    Attributes:
        n_train: training scenes (paired, with ground truth).
        n_test: test scenes (paired, with ground truth and judgments).
        n_domain: unpaired samples per domain (albedo and shade, from other scenes).
        height, width: image size in pixels.
        seed: base seed.
        lidar: LiDAR sensor mode, one of ``LIDAR_MODES`` ("ideal", "reflectivity",
            "intensity"; docs/data.md). Only ``lidar/`` depends on it.
    """

    n_train: int = 2000
    n_test: int = 100
    n_domain: int = 400
    height: int = 240
    width: int = 320
    seed: int = 0
    lidar: str = DEFAULT_LIDAR_MODE

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "lidar":
                if not isinstance(v, str):
                    raise TypeError(f"lidar must be a str, got {v!r}")
                check_lidar_mode(v)
            elif not isinstance(v, (int, np.integer)) or isinstance(v, bool):
                raise TypeError(f"{f.name} must be an int, got {v!r}")
        if min(self.n_train, self.n_test, self.n_domain) < 0:
            raise ValueError("scene counts must be >= 0")
        if self.n_train + self.n_test == 0:
            raise ValueError("need at least one train or test scene")
        if self.height < 32 or self.width < 32:
            raise ValueError(
                f"image size must be at least 32 x 32, got {self.height} x {self.width}"
            )

    def to_dict(self) -> dict[str, int | str]:
        return {k: v if k == "lidar" else int(v) for k, v in asdict(self).items()}


def encode_gamma(x: np.ndarray) -> np.ndarray:
    """Linear values in [0, 1] -> stored uint8 ``round(255 * x ** (1 / 2.2))``."""
    return np.clip(np.rint(np.clip(x, 0.0, 1.0) ** (1.0 / GAMMA) * 255.0), 0, 255).astype(np.uint8)


def _rng(seed: int, stream: str, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), _STREAMS[stream], int(index)]))


def render_synthetic_scene(
    index: int,
    *,
    seed: int = 0,
    stream: str = "train",
    height: int = 240,
    width: int = 320,
    shadows: bool = True,
    lidar: str | bool | None = DEFAULT_LIDAR_MODE,
) -> tuple[Render, np.random.Generator]:
    """Render scene ``index`` of ``stream`` ("train", "test", "albedo", "shade") in memory.

    Args:
        lidar: the LiDAR sensor mode ("ideal", "reflectivity", "intensity"); True for
            the default mode, False or None for no LiDAR.

    Returns the :class:`~liet.data.synthetic.render.Render` and the generator, which
    continues the scene's random stream (used for its judgments; the same whatever the
    LiDAR mode).
    """
    rng = _rng(seed, stream, index)
    scene = sample_scene(rng, height, width)
    if lidar is True:
        lidar = DEFAULT_LIDAR_MODE
    cfg = LidarConfig(mode=lidar) if lidar else None
    return render_scene(scene, rng, shadows=shadows, lidar=cfg), rng


def _task(args: tuple[str, dict[str, Any], str, int]) -> dict[str, Any]:
    """Render and write one scene (runs in a worker process)."""
    out_s, cfg, stream, index = args
    out = Path(out_s)
    h, w, seed = cfg["height"], cfg["width"], cfg["seed"]
    if stream in ("albedo", "shade"):
        r, _ = render_synthetic_scene(
            index,
            seed=seed,
            stream=stream,
            height=h,
            width=w,
            shadows=stream == "shade",
            lidar=False,
        )
        name = f"{stream}_{index:06d}"
        write_image(out / "domains" / stream / f"{name}.png", encode_gamma(getattr(r, stream)))
        return {"stream": stream, "name": name}
    r, rng = render_synthetic_scene(
        index, seed=seed, stream=stream, height=h, width=w, lidar=cfg["lidar"]
    )
    assert r.lidar is not None and r.lidar_mask is not None
    name = f"{stream}_{index:06d}"
    stored_albedo = encode_gamma(r.albedo)
    write_image(out / "image" / f"{name}.png", encode_gamma(r.image))
    write_image(out / "albedo" / f"{name}.png", stored_albedo)
    write_image(out / "shade" / f"{name}.png", encode_gamma(r.shade))
    write_lidar(out / "lidar" / f"{name}.png", r.lidar)
    write_mask(out / "mask" / f"{name}.png", r.lidar_mask)
    write_mask(out / "shadow" / f"{name}.png", r.shadow)
    result: dict[str, Any] = {
        "stream": stream,
        "name": name,
        "shadow": float(r.shadow.mean()),
        "lidar": float(r.lidar_mask.mean()),
    }
    if stream == "test":
        result["judgments"] = sample_judgments(
            rng, r.albedo, stored_albedo, r.material, r.sky, r.shadow, r.lit
        )
    return result


def _init_worker() -> None:
    import cv2

    cv2.setNumThreads(1)


def _run_tasks(
    tasks: list[tuple[str, dict[str, Any], str, int]], workers: int, progress: bool
) -> list[dict[str, Any]]:
    from tqdm import tqdm

    results: list[dict[str, Any]] = []
    bar = tqdm(
        total=len(tasks), desc="liet synthetic", unit="scene", disable=not progress, file=sys.stderr
    )
    try:
        if workers <= 1:
            for t in tasks:
                results.append(_task(t))
                bar.update(1)
        else:
            # "spawn", never "fork": a forked child of a process whose OpenCV / OpenMP thread
            # pools are running can deadlock on a lock some thread held at fork time.
            with mp.get_context("spawn").Pool(workers, initializer=_init_worker) as pool:
                for res in pool.imap_unordered(_task, tasks, chunksize=4):
                    results.append(res)
                    bar.update(1)
    finally:
        bar.close()
    return results


def _write_judgments(path: Path, rows: list[tuple[str, Judgment]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        f.write(_JUDGMENT_HEADER)
        for name, j in rows:
            f.write(f"{name},{j.ax},{j.ay},{j.bx},{j.by},{j.darker},{j.weight:.2f}\n")


def _balanced(
    rows: list[tuple[str, Judgment]], rng: np.random.Generator
) -> list[tuple[str, Judgment]]:
    """A random subset with a third E (the "balanced" set; NTT-IID calls its own
    extracted.csv), in the original order."""
    e_idx = [i for i, (_, j) in enumerate(rows) if j.darker == "E"]
    ne_idx = [i for i, (_, j) in enumerate(rows) if j.darker != "E"]
    n_e = min(len(e_idx), len(ne_idx) // 2)
    n_ne = min(len(ne_idx), 2 * n_e)
    keep = set(rng.choice(e_idx, n_e, replace=False).tolist()) if n_e else set()
    keep |= set(rng.choice(ne_idx, n_ne, replace=False).tolist()) if n_ne else set()
    return [rows[i] for i in sorted(keep)]


def generate_synthetic_dataset(
    out: str | os.PathLike,
    config: SyntheticConfig | None = None,
    *,
    workers: int | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Generate a dataset into ``out`` (absent or empty) and return its stamp.

    Prefer :func:`ensure_synthetic_dataset`, which adds caching, atomic replacement and
    locking on top of this.

    Args:
        out: target folder.
        config: parameters (default :class:`SyntheticConfig()`).
        workers: worker processes (default: min(2, CPU count), or 1 for sets under 64
            scenes); the output does not depend on it.
        progress: show a tqdm progress bar on stderr.
    """
    config = config or SyntheticConfig()
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise DatasetError(f"{out} is not empty; refusing to generate into it")
    out.mkdir(parents=True, exist_ok=True)
    cfg = config.to_dict()
    tasks = (
        [(str(out), cfg, "test", i) for i in range(config.n_test)]
        + [(str(out), cfg, "train", i) for i in range(config.n_train)]
        + [(str(out), cfg, "albedo", i) for i in range(config.n_domain)]
        + [(str(out), cfg, "shade", i) for i in range(config.n_domain)]
    )
    if workers is None:
        # a spawned worker costs seconds of imports: small sets render faster in-process
        workers = min(2, os.cpu_count() or 1) if len(tasks) >= 64 else 1
    t0 = time.perf_counter()
    results = _run_tasks(tasks, workers, progress)
    seconds = time.perf_counter() - t0

    by_stream: dict[str, list[dict[str, Any]]] = {s: [] for s in _STREAMS}
    for r in results:
        by_stream[r["stream"]].append(r)
    for s in by_stream.values():
        s.sort(key=lambda r: r["name"])
    (out / "splits").mkdir(exist_ok=True)
    for split in ("train", "test"):
        (out / "splits" / f"{split}.txt").write_text(
            "".join(f"{r['name']}\n" for r in by_stream[split])
        )
    rows = [(r["name"], j) for r in by_stream["test"] for j in r["judgments"]]
    if rows:
        _write_judgments(out / "judgments" / "all.csv", rows)
        rng = np.random.default_rng(np.random.SeedSequence([config.seed, 99]))
        _write_judgments(out / "judgments" / "balanced.csv", _balanced(rows, rng))
        _write_judgments(
            out / "judgments" / "shadow.csv", [(n, j) for n, j in rows if j.shadow_pair]
        )
    paired = by_stream["train"] + by_stream["test"]
    labels = [j.darker for _, j in rows]
    stamp = {
        "generator": _GENERATOR,
        "version": GENERATOR_VERSION,
        "params": cfg,
        "complete": True,
        "encoding": "gamma",  # files store x ** (1 / 2.2): linearise with x ** 2.2
        "lidar": LidarConfig(mode=config.lidar).describe(),
        "created": time.time(),
        "seconds": round(seconds, 2),
        "workers": workers,
        "stats": {
            "scenes": len(results),
            "shadow_fraction": round(float(np.mean([r["shadow"] for r in paired])), 4),
            "lidar_fraction": round(float(np.mean([r["lidar"] for r in paired])), 4),
            "judgments": len(rows),
            "judgments_E_fraction": round(labels.count("E") / len(labels), 4) if labels else None,
            "shadow_pairs": sum(j.shadow_pair for _, j in rows),
        },
    }
    (out / STAMP_FILE).write_text(json.dumps(stamp, indent=2) + "\n")
    return stamp


def read_stamp(root: str | os.PathLike) -> dict[str, Any] | None:
    """The stamp of a generated dataset, or None if absent or unreadable."""
    path = Path(root) / STAMP_FILE
    try:
        stamp = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return stamp if isinstance(stamp, dict) else None


def _stamp_matches(root: Path, config: SyntheticConfig) -> bool:
    stamp = read_stamp(root)
    return bool(
        stamp
        and stamp.get("generator") == _GENERATOR
        and stamp.get("version") == GENERATOR_VERSION
        and stamp.get("params") == config.to_dict()
        and stamp.get("complete")
    )


def default_dataset_root(config: SyntheticConfig | None = None, **params: Any) -> Path:
    """Where the synthetic dataset for ``config`` (or for the fields ``params``) is cached.

    ``$LIET_DATA_DIR/synthetic-v<k>-<mode>`` if ``LIET_DATA_DIR`` is set, else
    ``$XDG_CACHE_HOME/liet/synthetic-v<k>-<mode>`` (``~/.cache/liet/...``), with ``k`` the
    generator version and ``mode`` the LiDAR mode; ``$LIET_SYNTHETIC_DIR``, if set, is
    the exact folder of the default dataset (other LiDAR modes get a ``-<mode>``
    suffix). Other non-default parameters add a ``-<hash>`` suffix so that, e.g., a tiny
    test dataset never replaces the default one.

    Args:
        config: the parameters; or give them as keywords (``lidar="ideal"``, ...).

    Raises:
        TypeError: both ``config`` and keywords, or an unknown keyword.
    """
    if config is not None and params:
        raise TypeError("give either a SyntheticConfig or keyword parameters, not both")
    config = config if config is not None else SyntheticConfig(**params)
    others = {k: v for k, v in config.to_dict().items() if k != "lidar"}
    suffix = ""
    if others != {k: v for k, v in SyntheticConfig().to_dict().items() if k != "lidar"}:
        digest = hashlib.sha1(json.dumps(others, sort_keys=True).encode()).hexdigest()[:8]
        suffix = f"-{digest}"
    explicit = os.environ.get("LIET_SYNTHETIC_DIR")
    if explicit:
        base = Path(explicit).expanduser()
        if config.lidar != DEFAULT_LIDAR_MODE:
            suffix = f"-{config.lidar}{suffix}"
        return base.with_name(base.name + suffix) if suffix else base
    data_dir = os.environ.get("LIET_DATA_DIR")
    if data_dir:
        parent = Path(data_dir).expanduser()
    else:
        cache = os.environ.get("XDG_CACHE_HOME")
        parent = (Path(cache).expanduser() if cache else Path.home() / ".cache") / "liet"
    return parent / f"synthetic-v{GENERATOR_VERSION}-{config.lidar}{suffix}"


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    """An exclusive advisory lock on ``path`` (fcntl; a no-op where unavailable)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        yield
        return
    with open(path, "a+") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def ensure_synthetic_dataset(
    root: str | os.PathLike | None = None,
    *,
    workers: int | None = None,
    progress: bool = True,
    force: bool = False,
    **params: Any,
) -> Path:
    """Return the folder of a complete synthetic dataset, generating it if needed.

    The dataset is generated on first use and reused afterwards; a folder whose stamp has
    another generator version or other parameters is regenerated. Generation writes into
    a temporary sibling folder that is renamed into place when complete, under a lock
    file, so concurrent callers (e.g. DDP ranks) wait for one generator and then share it.

    Args:
        root: dataset folder (default :func:`default_dataset_root` for these parameters).
            An existing folder that is not a liet synthetic dataset is never replaced.
        workers: generator processes (default min(2, CPU count)).
        progress: show a progress bar.
        force: regenerate even if the stamp matches (unless another process regenerated
            it while this one waited for the lock).
        **params: fields of :class:`SyntheticConfig` (n_train, n_test, n_domain, height,
            width, seed, lidar); unknown names raise ``TypeError``, an unknown LiDAR
            mode ``ValueError``.

    Raises:
        DatasetError: ``root`` exists, is not empty and is not a synthetic dataset.
    """
    config = SyntheticConfig(**params)
    root = Path(root).expanduser() if root is not None else default_dataset_root(config)
    if not force and _stamp_matches(root, config):
        return root
    started = time.time()
    root.parent.mkdir(parents=True, exist_ok=True)
    with _locked(root.parent / f".{root.name}.lock"):
        if _stamp_matches(root, config):
            stamp = read_stamp(root) or {}
            if not force or float(stamp.get("created", 0)) >= started:
                return root
        if root.exists():
            stamp = read_stamp(root)
            is_ours = stamp is not None and stamp.get("generator") == _GENERATOR
            if not is_ours and (not root.is_dir() or any(root.iterdir())):
                raise DatasetError(
                    f"{root} exists and is not a liet synthetic dataset (no {STAMP_FILE}); "
                    "refusing to replace it"
                )
        for stale in root.parent.glob(f".{root.name}.tmp-*"):  # left by a killed generator
            shutil.rmtree(stale, ignore_errors=True)
        tmp = root.parent / f".{root.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        try:
            generate_synthetic_dataset(tmp, config, workers=workers, progress=progress)
            if root.exists():
                old = root.parent / f".{root.name}.old-{uuid.uuid4().hex[:8]}"
                os.replace(root, old)
                os.replace(tmp, root)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(tmp, root)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
    return root
