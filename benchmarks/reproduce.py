#!/usr/bin/env python
"""Reproduce the LIET paper's comparisons (Tables 1, 3, 4) on the embedded synthetic data.

Trains USI3D, IID-LI and LIET (and the ablations) with their CPU-sized quick presets,
all with the same budget (iterations and a wall-clock cap), data and seed; evaluates
them and the four classic baselines on the synthetic test split; writes the tables
(Markdown + JSON) and a figure of decompositions on scenes with strong cast shadows.

    python benchmarks/reproduce.py                       # the whole study (hours on 2 cores)
    python benchmarks/reproduce.py --only usi3d,iid_li,liet --iters 500 --minutes 10
    python benchmarks/reproduce.py --eval-only           # re-score finished runs

Runs already finished in ``--out`` are reused (delete a run folder to retrain it), and an
interrupted run resumes from its last checkpoint (``resume=auto``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from liet.train.methods import get_method

REPO = Path(__file__).resolve().parents[1]

# name -> (method, overrides): Table 1 models, then the Table 3 / Table 4 variants
STUDY: dict[str, tuple[str, list[str]]] = {
    "usi3d": ("usi3d", []),  # USI3D** (with smoothness, the original)
    "iid_li": ("iid_li", []),  # IID-LI** (with smoothness, the original)
    "liet": ("liet", []),  # LIET** (no smoothness, the paper's)
    "liet_no_aa": ("liet", ["loss.aa=0"]),
    "liet_no_in": ("liet", ["loss.instance_norm=false"]),
    "liet_no_gray": ("liet", ["loss.grayscale=false"]),
    "liet_no_ilc": ("liet", ["loss.ilc=false"]),
    "liet_smooth": ("liet", ["loss.smooth=1"]),
    "usi3d_no_smooth": ("usi3d", ["loss.smooth=0"]),
    "iid_li_no_smooth": ("iid_li", ["loss.smooth=0"]),
    # diagnosis: IID-LI's intensity-consistency term ties gray albedo to raw LiDAR intensity
    "iid_li_no_ic": ("iid_li", ["loss.ic=0"]),
}
BASELINES = ("baseline_r", "baseline_s", "retinex", "color_retinex")
# diagnostics: what the LiDAR says about albedo (see _diagnostics)
DIAGNOSTICS = ("lidar_as_albedo", "liet_lidar_path")
COLUMNS = [
    ("balanced/whdr", "WHDR bal."), ("all/whdr", "WHDR all"),
    ("balanced/whdr_shadow_edge", "WHDR shadow"),
    ("balanced/f_score", "F bal."), ("balanced/precision", "P bal."),
    ("balanced/recall", "R bal."), ("all/f_score", "F all"),
    ("si_lmse_albedo", "si-LMSE R"), ("si_lmse_shade", "si-LMSE S"),
    ("shadow_leakage", "leakage"),
]


def _score(result: dict, key: str) -> float | None:
    """``result[key]``; scores cached before the balanced set was named so carry the
    ``sampled/`` prefix instead of ``balanced/``."""
    if key in result:
        return result[key]
    return result.get(key.replace("balanced/", "sampled/", 1))


def _train_command(name: str, run_dir: Path, iters: int, minutes: float, seed: int,
                   threads: int, extra: list[str]) -> list[str]:
    """The recipe command line of one study entry; a key given again later (the entry's
    overrides, then ``extra``) replaces the earlier value (recipes reject duplicate keys)."""
    recipe, overrides = STUDY[name]
    method = get_method(recipe)
    items = [f"iters={iters}", f"max_train_minutes={minutes}", f"seed={seed}",
             f"threads={threads}", f"run_dir={run_dir}", "progress=false", "image_every=0",
             f"eval_every={max(1, iters // 4)}",  # a learning curve (eval/* in log.jsonl)
             "resume=auto",  # a new run, or the interrupted one continued from its checkpoint
             *overrides, *extra]
    merged: dict[str, str] = {}
    for item in items:
        key = item.split("=", 1)[0]
        merged.pop(key, None)
        merged[key] = item
    launch = [str(method.script)] if method.script is not None else ["-m", "liet.train", recipe]
    return [sys.executable, *launch, "--config", str(method.preset_path("quick")),
            *merged.values()]


def train_all(names: list[str], out: Path, iters: int, minutes: float, seed: int,
              extra: list[str], jobs: int) -> None:
    """Train every study entry not finished before, ``jobs`` at a time.

    Each run gets ``cpu_count // jobs`` torch threads: the quick presets' small networks
    are bound by per-operation overheads, so two one-thread runs side by side finish
    about twice as fast as two two-thread runs one after the other (benchmarks/RESULTS.md).
    A run's output goes to ``<run_dir>/train.log``; ``DONE`` marks a finished run.
    """
    threads = max(1, (os.cpu_count() or 1) // max(1, jobs))
    for item in extra:  # an explicit threads=N override wins (it comes last on the line)
        if item.startswith("threads="):
            threads = int(item.split("=", 1)[1])
    queue = []
    for name in names:
        run_dir = out / "runs" / name
        if (run_dir / "DONE").is_file():
            print(f"[{name}] finished before: reusing {run_dir}", flush=True)
        else:
            queue.append(name)
    running: dict[str, tuple[subprocess.Popen, float, Path]] = {}
    failed = []
    while queue or running:
        while queue and len(running) < max(1, jobs):
            name = queue.pop(0)
            run_dir = out / "runs" / name
            run_dir.mkdir(parents=True, exist_ok=True)
            cmd = _train_command(name, run_dir, iters, minutes, seed, threads, extra)
            print(f"[{name}] {' '.join(cmd[1:])}", flush=True)
            log = open(run_dir / "train.log", "a")
            running[name] = (subprocess.Popen(cmd, cwd=REPO, stdout=log, stderr=subprocess.STDOUT),
                             time.perf_counter(), run_dir)
        time.sleep(2)
        for name, (proc, t0, run_dir) in list(running.items()):
            if proc.poll() is None:
                continue
            del running[name]
            seconds = time.perf_counter() - t0
            if proc.returncode != 0:
                failed.append(name)
                print(f"[{name}] FAILED (exit {proc.returncode}); see {run_dir / 'train.log'}",
                      flush=True)
                continue
            steps = _last_step(run_dir)
            (run_dir / "DONE").write_text(json.dumps(
                {"seconds": round(seconds, 1), "steps": steps, "threads": threads,
                 "parallel_jobs": jobs}))
            print(f"[{name}] done: {steps} iterations in {seconds:.0f} s", flush=True)
    if failed:
        raise SystemExit(f"training failed for {', '.join(failed)} (rerun to resume them)")


def _last_step(run_dir: Path) -> int | None:
    log = run_dir / "log.jsonl"
    if not log.is_file():
        return None
    step = None
    for line in log.read_text().splitlines():
        try:
            step = json.loads(line).get("step", step)
        except json.JSONDecodeError:
            continue
    return step


def _checkpoint(run_dir: Path) -> Path:
    for cand in (run_dir / "model.safetensors", *sorted(run_dir.glob("**/model.safetensors"))):
        if cand.is_file():
            return cand
    raise FileNotFoundError(f"no model.safetensors under {run_dir}")


def _diagnostics():
    """The two diagnostic "models" (built on ``DecompositionModel``, so its input checks,
    padding and inference mode apply); imported lazily like the rest of liet here."""
    import numpy as np
    import torch
    from scipy.ndimage import distance_transform_edt

    from liet.models.base import DecompositionModel

    class LidarAsAlbedo(DecompositionModel):
        """Albedo = the LiDAR intensity, each pixel filled from its nearest return (gray;
        shade = image / albedo): how well raw LiDAR orders the judged pairs."""

        needs_lidar = True

        def _decompose(self, image, lidar, mask):
            out = []
            for lid, m in zip(lidar[:, 0].cpu().numpy(), mask[:, 0].cpu().numpy() > 0):
                if not m.any():
                    out.append(np.full(lid.shape, 0.5, np.float32))
                    continue
                _, (ii, jj) = distance_transform_edt(~m, return_indices=True)
                out.append(np.clip(lid[ii, jj], 1e-3, 1.0))
            albedo = torch.from_numpy(np.stack(out)).to(image)[:, None].expand(-1, 3, -1, -1)
            return albedo.contiguous(), (image / albedo).clamp(0, 1)

    class LidarPathAlbedo(DecompositionModel):
        """A trained LIET's LiDAR-encoder path, ``x_RL = G_R(c_L, f_L(p_L)_R)`` and ``x_SL``:
        the albedo that L_AA aligns the image path's albedo to."""

        needs_lidar = True

        def __init__(self, model) -> None:
            super().__init__()
            self.model = model
            self.size_multiple = model.size_multiple

        def _decompose(self, image, lidar, mask):
            m = self.model
            c, p = m.encode("L", m.to_network(lidar))
            codes = m.map_style("L", p)
            return (m.from_network(m.decode("R", c, codes["R"])),
                    m.from_network(m.decode("S", c, codes["S"])))

    return LidarAsAlbedo, LidarPathAlbedo


def evaluate_all(out: Path, root: Path, names: list[str]) -> dict[str, dict]:
    """Scores of the baselines and the finished runs on the test split.

    Each score is cached next to what it scores (``<run>/eval_test.json``,
    ``<out>/baselines/<name>.json``) with the checkpoint's (or the dataset's) stamp, so a
    rerun re-scores only what changed.
    """
    import liet
    from liet.eval import evaluate_model

    dataset_stamp = json.loads((root / "VERSION.json").read_text()).get("created")
    results: dict[str, dict] = {}
    for name in [*BASELINES, *DIAGNOSTICS, *names]:
        ckpt = run_dir = None
        if name in BASELINES or name == "lidar_as_albedo":
            cache, stamp = out / "baselines" / f"{name}.json", {"dataset": dataset_stamp}
        else:
            run_dir = out / "runs" / ("liet" if name == "liet_lidar_path" else name)
            if name == "liet_lidar_path" and "liet" not in names:
                continue
            if not (run_dir / "DONE").is_file():
                continue
            if not (run_dir / "DONE").is_file():
                continue
            ckpt = _checkpoint(run_dir)
            st = ckpt.stat()
            cache = run_dir / ("eval_lidar_path.json" if name == "liet_lidar_path"
                               else "eval_test.json")
            stamp = {"dataset": dataset_stamp, "checkpoint": [st.st_size, st.st_mtime_ns]}
        r = None
        if cache.is_file():
            cached = json.loads(cache.read_text())
            if cached.get("stamp") == json.loads(json.dumps(stamp)):
                r = cached["results"]
        if r is None:
            if name in BASELINES:
                model = liet.create_model(name)
            elif name == "lidar_as_albedo":
                model = _diagnostics()[0]()
            elif name == "liet_lidar_path":
                model = _diagnostics()[1](liet.load_model(ckpt))
            else:
                model = liet.load_model(ckpt)
            t0 = time.perf_counter()
            r = evaluate_model(model, root, split="test")
            r["eval_seconds"] = round(time.perf_counter() - t0, 1)
            cache.parent.mkdir(parents=True, exist_ok=True)
            cache.write_text(json.dumps({"stamp": stamp, "results": r}, default=str))
        if run_dir is not None:
            r["train"] = json.loads((run_dir / "DONE").read_text())
        results[name] = r
        bal = _score(r, "balanced/whdr")
        print(f"[eval] {name}: WHDR bal. {float('nan') if bal is None else bal:.4f}, "
              f"all {r.get('all/whdr', float('nan')):.4f}, "
              f"leakage {r.get('shadow_leakage', float('nan')):.3f}", flush=True)
    return results


def table(results: dict[str, dict], names: list[str]) -> str:
    head = "| model | " + " | ".join(c for _, c in COLUMNS) + " | train |"
    rows = [head, "|" + "---|" * (len(COLUMNS) + 2)]
    for name in names:
        if name not in results:
            continue
        r = results[name]
        cells = []
        for key, _ in COLUMNS:
            v = _score(r, key)
            cells.append("–" if v is None or v != v else f"{v:.3f}")
        t = r.get("train")
        budget = f"{t['steps']} it, {t['seconds'] / 60:.1f} min" if t else "–"
        rows.append(f"| {name} | " + " | ".join(cells) + f" | {budget} |")
    return "\n".join(rows)


def learning_curves(out: Path, names: list[str]) -> str:
    """Markdown table: balanced WHDR on the test split at each evaluation of each run."""
    curves: dict[str, dict[int, float]] = {}
    for name in names:
        log = out / "runs" / name / "log.jsonl"
        if not log.is_file():
            continue
        for line in log.read_text().splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            value = _score(rec, "eval/balanced/whdr")
            if value is not None:
                curves.setdefault(name, {})[rec["step"]] = value
    steps = sorted({s for c in curves.values() for s in c})
    if not steps:
        return ""
    rows = ["| model | " + " | ".join(f"it {s}" for s in steps) + " |",
            "|" + "---|" * (len(steps) + 1)]
    for name, c in curves.items():
        rows.append(f"| {name} | " + " | ".join(f"{c[s]:.3f}" if s in c else "–" for s in steps)
                    + " |")
    return "\n".join(rows)


def figure(out: Path, root: Path, path: Path, n_scenes: int = 3) -> None:
    """Input, LiDAR (cividis), the true albedo, and albedo / shade of USI3D, IID-LI and LIET
    on the test scenes with the most cast shadow."""
    import cv2
    import numpy as np
    import torch

    import liet
    from liet.data.io import read_image, read_lidar, read_mask

    names = (root / "splits" / "test.txt").read_text().split()
    shadow = {n: cv2.imread(str(root / "shadow" / f"{n}.png"), cv2.IMREAD_GRAYSCALE).mean()
              for n in names}
    chosen = sorted(names, key=lambda n: -shadow[n])[:n_scenes]
    models = {}
    for name, label in (("usi3d", "USI3D"), ("iid_li", "IID-LI"), ("liet", "LIET")):
        run_dir = out / "runs" / name
        if (run_dir / "DONE").is_file():
            models[label] = liet.load_model(_checkpoint(run_dir))

    def u8(t: torch.Tensor) -> np.ndarray:
        a = (t.clamp(0, 1).permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
        return cv2.cvtColor(a, cv2.COLOR_RGB2BGR) if a.shape[2] == 3 else a

    def label(img: np.ndarray, text: str) -> np.ndarray:
        bar = np.full((22, img.shape[1], 3), 255, np.uint8)
        cv2.putText(bar, text, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        return np.vstack([bar, img])

    rows = []
    for n in chosen:
        image = torch.from_numpy(read_image(root / "image" / f"{n}.png")).permute(2, 0, 1)
        lidar_np = read_lidar(root / "lidar" / f"{n}.png")
        mask_np = read_mask(root / "mask" / f"{n}.png")
        lidar = torch.from_numpy(lidar_np)[None]
        mask = torch.from_numpy(mask_np.astype(np.float32))[None]
        # sparse scan points, grown to 3 x 3 so they show at print size; black = no return
        grown = cv2.dilate(np.where(mask_np, lidar_np, 0).astype(np.float32), np.ones((3, 3)))
        seen = cv2.dilate(mask_np.astype(np.uint8), np.ones((3, 3))) > 0
        lid = cv2.applyColorMap((grown * 255).round().astype(np.uint8), cv2.COLORMAP_CIVIDIS)
        lid[~seen] = 0
        gt = torch.from_numpy(read_image(root / "albedo" / f"{n}.png")).permute(2, 0, 1)
        tiles = [label(u8(image), "input"), label(lid, "LiDAR intensity"),
                 label(u8(gt), "true albedo")]
        for lab, model in models.items():
            kw = {"lidar": lidar[None], "mask": mask[None]} if model.needs_lidar else {}
            a, s = model.decompose(image[None], **kw)
            tiles += [label(u8(a[0]), f"{lab} albedo"), label(u8(s[0]), f"{lab} shade")]
        rows.append(np.hstack(tiles))
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.vstack(rows), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"[figure] {path} (scenes {', '.join(chosen)})", flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(REPO / "runs" / "reproduce"), help="study folder")
    p.add_argument("--only", default=",".join(STUDY), help="comma-separated study entries")
    p.add_argument("--iters", type=int, default=1000, help="training iterations per model")
    p.add_argument("--minutes", type=float, default=40.0, help="wall-clock cap per model")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=2,
                   help="runs trained side by side (each with cpu_count // jobs threads)")
    p.add_argument("--eval-only", action="store_true", help="score finished runs, train nothing")
    p.add_argument("--figure", default=str(REPO / "docs" / "results.png"))
    p.add_argument("overrides", nargs="*", help="key=value overrides passed to every recipe")
    args = p.parse_args(argv)
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

    from liet.data import ensure_synthetic_dataset

    out = Path(args.out)
    names = [n.strip() for n in args.only.split(",") if n.strip()]
    unknown = [n for n in names if n not in STUDY]
    if unknown:
        p.error(f"unknown study entries {unknown}; valid: {', '.join(STUDY)}")
    root = ensure_synthetic_dataset()
    if not args.eval_only:
        train_all(names, out, args.iters, args.minutes, args.seed, args.overrides, args.jobs)
    results = evaluate_all(out, root, names)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(results, indent=1, default=str))
    md = ["# Results on the embedded synthetic test split", "",
          f"Command: `python benchmarks/reproduce.py --iters {args.iters} --minutes "
          f"{args.minutes} --only {','.join(names)}`", "",
          table(results, [*BASELINES, *names]), "",
          "Diagnostics (what the LiDAR says about albedo):", "",
          table(results, list(DIAGNOSTICS)), "",
          "Balanced WHDR during training (the learning curves):", "",
          learning_curves(out, names)]
    (out / "results.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    figure(out, root, Path(args.figure))
    return 0


if __name__ == "__main__":
    sys.exit(main())
