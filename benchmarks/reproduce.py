#!/usr/bin/env python
"""The study: the LIET paper's comparisons (Tables 1, 3, 4) and the LiDAR-path variants on
the embedded synthetic data, with seeds, on several LiDAR sensor modes.

One command trains, resumes, scores and reports every entry of :data:`ENTRIES` (the one
table to edit) on every sensor mode (``data.lidar``) and seed it runs with:

    python benchmarks/reproduce.py --dry-run            # what would run, and its status
    python benchmarks/reproduce.py                      # the whole study (hours on 2 cores)
    python benchmarks/reproduce.py --groups table1 --seeds 1 --iters 500   # a quick pass
    python benchmarks/reproduce.py --eval-only          # re-score and re-report, train nothing

Entries, modes and seeds:

- headline entries (usi3d, iid_li, liet, liet_anchored and liet_anchored_aa_schedule, the
  quick preset's LIET) run with 3 seeds on ``--modes``
  (default ``ideal,intensity``: the control and the most realistic sensor); the others
  (ablations) with ``--ablation-seeds`` seeds (default 1) on ``--ablation-modes`` (default:
  the first of ``--modes``). USI3D ignores the LiDAR: it is trained once per seed (folder
  ``any``) and shown for every mode;
- ``--only``, ``--groups``, ``--modes`` and ``--seeds`` select subsets.

Runs (``<out>/runs/<entry>/<mode>/seed<k>``) are trained ``--jobs`` side by side (default
2, one thread each on a 2-core machine), headline entries and seed 0 first; each logs its
test evaluations every ``--eval-every`` iterations (the learning curves; LIET runs add the
LiDAR-path diagnostics). A finished run is reused (``DONE``), an interrupted one resumes
from its checkpoint (``resume=auto``), one finished with fewer iterations than asked now is
continued, and one trained with other settings than its entry's now (*stale*) stops the
driver until it is set aside (``--stale retrain``) or removed.

Outputs: ``<out>/results.md`` and ``results.json`` (per mode: mean ± spread over seeds of
the figures, the budget, the learning curves and their flatness, the decisive checks),
``docs/learning_curves.png`` and ``docs/results.png`` (``--curves``, ``--figure``), and with
``--kitti DIR`` the same decompositions of two real KITTI frames in
``docs/results_kitti.png`` (not for the repository: KITTI's licence is non-commercial).
Conventions: ``benchmarks/_study_report.py``; run folders: ``benchmarks/_study_runs.py``;
scores and their caches: ``benchmarks/_study_scores.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if __name__ == "__main__" and Path(sys.path[0] or os.curdir).resolve() == Path(__file__).resolve().parent:
    # Run as a script, this folder heads sys.path: the checkout's root goes there instead,
    # so that ``benchmarks._study_*`` and this checkout's ``liet`` are the ones imported.
    sys.path[0] = str(REPO)

from benchmarks._study_report import Check  # noqa: E402
from benchmarks._study_runs import ANY_MODE, Entry, merge_overrides  # noqa: E402

# =========================================================================== the table
#: LIET's LiDAR-path settings (docs/lidar_path.md): the one place to set them. Every
#: ``liet_anchored*`` entry starts from these: the anchor and L_AA's statistics over the
#: observed points, with L_AA from the first iteration. Given explicitly, all four keys, so
#: that an entry does not change with the preset.
ANCHORED: list[str] = ["loss.anchor=100", "loss.aa_masked_statistics=true",
                       "loss.aa_start=0", "loss.aa_ramp=0"]
#: L_AA off for 250 iterations, then ramped in over 250: with :data:`ANCHORED`, the quick
#: preset's LiDAR path (``liet_anchored_aa_schedule``; measured on three seeds).
SCHEDULE: list[str] = ["loss.aa_start=250", "loss.aa_ramp=250"]
#: The same keys as eq. 9 writes them: every entry of "LIET as in the paper" starts from these.
PAPER_LIDAR_PATH: list[str] = ["loss.anchor=0", "loss.aa_masked_statistics=false",
                               "loss.aa_start=0", "loss.aa_ramp=0"]
#: The paper's network and crop sizes (for a GPU: group ``paper_size``, not run by default;
#: the quick presets' other settings stay, the VGG term included: off).
PAPER_SIZE: list[str] = ["model.dim=64", "model.style_dim=32", "model.mlp_dim=256",
                         "model.n_layer=5", "model.dis_dim=64", "data.crop=256"]
#: The paper's networks at the quick presets' crop (128): a probe of network size that a
#: 2-core CPU can train (group ``paper_nets``, not run by default; 12-16x the FLOPs of a quick
#: iteration, `benchmarks/flops.py --crop 128`: USI3D ~8 s per iteration on a 2-core Zen 5 in
#: bf16 on two threads, ~3.3 h for 1,500 iterations).
PAPER_NETS: list[str] = [o for o in PAPER_SIZE if not o.startswith("data.crop=")]


def uses_lidar(method: str) -> bool:
    """Whether the registered training ``method``'s model reads the LiDAR (a LiDAR domain,
    or LiDAR densified into its image input). A method that does not is trained once per
    seed and shown for every sensor mode."""
    from liet.models import MODELS  # the table is built at import; torch comes with it
    from liet.train.methods import get_method

    arch = MODELS.options(get_method(method).model).arch
    return "L" in arch.domains or bool(arch.densifier)


HEADLINE_SEEDS = 3


def _entry(name: str, method: str, overrides: list[str] | tuple[str, ...] = (),
           group: str = "table1", **kw) -> Entry:
    return Entry(name, method, tuple(merge_overrides(overrides).values()), group,
                 lidar_free=not uses_lidar(method), **kw)


def _anchored(name: str, extra: list[str], group: str = "anchored_ablations") -> Entry:
    return _entry(name, "liet", [*ANCHORED, *extra], group, base="liet_anchored")


def _paper_liet(name: str, extra: list[str], group: str, **kw) -> Entry:
    return _entry(name, "liet", [*PAPER_LIDAR_PATH, *extra], group, **kw)


def _without(setting: str) -> list[str]:
    """The anchored settings with ``setting``'s key set back to the paper's value."""
    return list(merge_overrides([*ANCHORED, *(p for p in PAPER_LIDAR_PATH
                                             if p.split("=")[0] == setting.split("=")[0])]).values())


ENTRIES: list[Entry] = [
    # Table 1: the learned models (paper settings) and LIET with its LiDAR path anchored
    _entry("usi3d", "usi3d", headline=True, seeds=HEADLINE_SEEDS),  # USI3D** (with smoothness)
    _entry("iid_li", "iid_li", headline=True, seeds=HEADLINE_SEEDS),  # IID-LI** (with smoothness)
    _paper_liet("liet", [], "table1", headline=True, seeds=HEADLINE_SEEDS),  # LIET** (no smoothness)
    _entry("liet_anchored", "liet", ANCHORED, headline=True, seeds=HEADLINE_SEEDS, base="liet"),
    # ... and with L_AA's schedule too: the quick preset's LIET
    _entry("liet_anchored_aa_schedule", "liet", [*ANCHORED, *SCHEDULE], headline=True,
           seeds=HEADLINE_SEEDS, base="liet_anchored"),
    # IID-LI's LiDAR terms: intensity consistency instance-normalised or off, and the
    # densification module trained by its own term only
    _entry("iid_li_ic_norm", "iid_li", ["loss.ic_normalize=true"], "iid_li_ic", base="iid_li"),
    _entry("iid_li_no_ic", "iid_li", ["loss.ic=0"], "iid_li_ic", base="iid_li"),
    _entry("iid_li_dense_detach", "iid_li", ["loss.dense_detach=true"], "iid_li_ic", base="iid_li"),
    # ... and replaced by nearest-return fill (no parameters): what a densifier can give
    _entry("iid_li_nearest_fill", "iid_li", ["model.densifier=nearest"], "iid_li_ic", base="iid_li"),
    # ... and intensity consistency in linear light (the albedo decoded from its gamma 2.2)
    _entry("iid_li_lidar_gamma", "iid_li", ["loss.lidar_gamma=2.2"], "iid_li_ic", base="iid_li"),
    # ... and weighed like the reconstructions (10, not 1)
    _entry("iid_li_lidar_gamma_ic10", "iid_li", ["loss.lidar_gamma=2.2", "loss.ic=10"], "iid_li_ic",
           base="iid_li_lidar_gamma"),
    # ... the same weight on the term as stored (gamma-encoded): what the decoding adds
    _entry("iid_li_ic10", "iid_li", ["loss.ic=10"], "iid_li_ic", base="iid_li"),
    # Table 3: smoothness
    _paper_liet("liet_smooth", ["loss.smooth=1"], "table3", base="liet"),
    _entry("usi3d_no_smooth", "usi3d", ["loss.smooth=0"], "table3", base="usi3d"),
    _entry("iid_li_no_smooth", "iid_li", ["loss.smooth=0"], "table3", base="iid_li"),
    # Table 4: LIET's parts
    _paper_liet("liet_no_aa", ["loss.aa=0"], "table4", base="liet"),
    _paper_liet("liet_no_in", ["loss.instance_norm=false"], "table4", base="liet"),
    _paper_liet("liet_no_gray", ["loss.grayscale=false"], "table4", base="liet"),
    _paper_liet("liet_no_ilc", ["loss.ilc=false"], "table4", base="liet"),
    # Table 4 on anchored LIET, and anchored LIET without each of its settings
    _anchored("liet_anchored_no_aa", ["loss.aa=0"]),
    _anchored("liet_anchored_no_in", ["loss.instance_norm=false"]),
    _anchored("liet_anchored_no_gray", ["loss.grayscale=false"]),
    _anchored("liet_anchored_no_ilc", ["loss.ilc=false"]),
    # ... and the quick preset (anchored, with the schedule) without L_AA's instance norm
    _entry("liet_anchored_aa_schedule_no_in", "liet",
           [*ANCHORED, *SCHEDULE, "loss.instance_norm=false"], "anchored_ablations",
           base="liet_anchored_aa_schedule"),
    _anchored("liet_anchored_smooth", ["loss.smooth=1"]),
    # anchored LIET with another L_AA form or a stronger anchor
    _anchored("liet_anchored_aa_ratio", ["loss.aa_mode=ratio"]),
    _anchored("liet_anchored_aa_flat", ["loss.aa_mode=flat"]),
    _anchored("liet_anchored_anchor300", ["loss.anchor=300"]),
    # ... and with an anchor that sets x_RL's brightness: not instance-normalised, x_RL decoded
    # to linear light like the LiDAR (lidar_gamma, which L_AA's comparison takes too)
    _anchored("liet_anchored_abs_anchor", ["loss.anchor_normalize=false", "loss.lidar_gamma=2.2"]),
    *(_entry(f"liet_anchored_without_{item.split('=', 1)[0].split('.')[-1]}", "liet",
             _without(item), "anchored_ablations", base="liet_anchored")
      for item in ANCHORED if item not in PAPER_LIDAR_PATH),
    # the headline entries at the paper's sizes (a GPU's rows; --groups paper_size)
    _entry("usi3d_paper_size", "usi3d", PAPER_SIZE, "paper_size", seeds=1, base="usi3d"),
    _entry("iid_li_paper_size", "iid_li", PAPER_SIZE, "paper_size", seeds=1, base="iid_li"),
    _paper_liet("liet_paper_size", PAPER_SIZE, "paper_size", seeds=1, base="liet"),
    _entry("liet_anchored_paper_size", "liet", [*ANCHORED, *PAPER_SIZE], "paper_size", seeds=1,
           base="liet_anchored"),
    # ... their networks at the quick crop (a CPU's probe of size; --groups paper_nets)
    _entry("usi3d_paper_nets", "usi3d", PAPER_NETS, "paper_nets", seeds=1, base="usi3d"),
    _entry("iid_li_paper_nets", "iid_li", PAPER_NETS, "paper_nets", seeds=1, base="iid_li"),
    _paper_liet("liet_paper_nets", PAPER_NETS, "paper_nets", seeds=1, base="liet"),
    _entry("liet_anchored_aa_schedule_paper_nets", "liet", [*ANCHORED, *SCHEDULE, *PAPER_NETS],
           "paper_nets", seeds=1, base="liet_anchored_aa_schedule"),
]
STUDY: dict[str, Entry] = {e.name: e for e in ENTRIES}
#: Groups run when ``--groups`` is not given.
DEFAULT_GROUPS = ("table1", "iid_li_ic", "table3", "table4", "anchored_ablations")
HEADLINE = tuple(e.name for e in ENTRIES if e.headline)
#: Entries of the decomposition figure (seed 0 of ``--figure-mode``).
FIGURE_ENTRIES = ("usi3d", "iid_li", "liet", "liet_anchored")
SHADOW_EDGE = "balanced/whdr_shadow_edge"
#: The decisive comparisons, checked on every mode.
CHECKS: list[Check] = [
    Check("anchored LIET beats USI3D on shadow-edge WHDR", "liet_anchored", "usi3d", SHADOW_EDGE),
    Check("anchored LIET beats USI3D on shadow leakage", "liet_anchored", "usi3d",
          "shadow_leakage", "closer_to_1"),
    Check("anchored LIET beats USI3D on balanced WHDR", "liet_anchored", "usi3d", "balanced/whdr"),
    Check("LIET of the quick preset beats USI3D on shadow-edge WHDR", "liet_anchored_aa_schedule",
          "usi3d", SHADOW_EDGE),
    Check("LIET of the quick preset beats USI3D on shadow leakage", "liet_anchored_aa_schedule",
          "usi3d", "shadow_leakage", "closer_to_1"),
    Check("LIET of the quick preset beats USI3D on balanced WHDR", "liet_anchored_aa_schedule",
          "usi3d", "balanced/whdr"),
    Check("removing L_AA makes anchored LIET worse", "liet_anchored", "liet_anchored_no_aa",
          "balanced/whdr"),
    Check("removing L_AA makes anchored LIET worse", "liet_anchored", "liet_anchored_no_aa",
          SHADOW_EDGE),
    Check("removing L_AA makes LIET worse (paper settings)", "liet", "liet_no_aa", "balanced/whdr"),
    *(Check(f"{name} beats Retinex on shadow-edge WHDR", name, "retinex", SHADOW_EDGE)
      for name in HEADLINE),
]
DEFAULT_MODES = ("ideal", "intensity")
DEFAULT_ITERS = 1000


# =========================================================================== the driver
def select_entries(only: str | None, groups: str | None) -> list[Entry]:
    """The entries named by ``--only`` (comma-separated), else those of ``--groups``
    (default :data:`DEFAULT_GROUPS`), in the table's order (``ValueError`` naming the
    unknown names)."""
    if only:
        names = [n.strip() for n in only.split(",") if n.strip()]
        unknown = [n for n in names if n not in STUDY]
        if unknown:
            raise ValueError(f"unknown study entries {unknown}; valid: {', '.join(STUDY)}")
        return [e for e in ENTRIES if e.name in names]
    chosen = [g.strip() for g in (groups or ",".join(DEFAULT_GROUPS)).split(",") if g.strip()]
    known = sorted({e.group for e in ENTRIES})
    unknown = [g for g in chosen if g not in known]
    if unknown:
        raise ValueError(f"unknown groups {unknown}; valid: {', '.join(known)}")
    return [e for e in ENTRIES if e.group in chosen]


def parse_seeds(spec: str | None, flag: str = "--seeds") -> list[int] | None:
    """``--seeds`` (and ``--ablation-seeds``): ``N`` (seeds 0..N-1) or a comma-separated
    list (``1,2``; one seed k: ``k,``); ``None`` keeps each entry's own count."""
    if spec is None:
        return None
    if "," in spec:
        seeds = [int(s) for s in spec.split(",") if s.strip()]
    else:
        seeds = list(range(int(spec)))
    if not seeds or min(seeds) < 0:
        raise ValueError(f"{flag} {spec!r}: give a count >= 1 or seeds >= 0")
    return seeds


def _modes(spec: str) -> list[str]:
    from liet.data.synthetic.sensor import check_lidar_mode

    return [check_lidar_mode(m.strip()) for m in spec.split(",") if m.strip()]


def _datasets(items: list[str]) -> dict[str, Path]:
    out = {}
    for item in items:
        mode, sep, folder = item.partition("=")
        if not sep or not folder:
            raise ValueError(f"--dataset {item!r}: give MODE=DIR")
        out[_modes(mode)[0]] = Path(folder).expanduser().resolve()
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Entries: " + ", ".join(f"{e.name} [{e.group}]" for e in ENTRIES))
    p.add_argument("--out", default=str(REPO / "runs" / "study"), help="study folder")
    p.add_argument("--only", help="comma-separated entries (instead of --groups)")
    p.add_argument("--groups", help=f"comma-separated groups (default {','.join(DEFAULT_GROUPS)})")
    p.add_argument("--modes", default=",".join(DEFAULT_MODES),
                   help="sensor modes (data.lidar) of the headline entries")
    p.add_argument("--ablation-modes", help="sensor modes of the other entries "
                   "(default: the first of --modes)")
    p.add_argument("--seeds", help="seeds of the headline entries: N (0..N-1) or a list '1,2' "
                   f"(default {HEADLINE_SEEDS})")
    p.add_argument("--ablation-seeds", default="1",
                   help="seeds of the other entries, as --seeds: N or a list (default 1)")
    p.add_argument("--iters", type=int, default=DEFAULT_ITERS, help="iterations per run")
    p.add_argument("--minutes", type=float, default=0.0,
                   help="wall-clock cap per run and session (0: none)")
    p.add_argument("--eval-every", type=int, default=0,
                   help="iterations between test evaluations (0: iters // 8)")
    p.add_argument("--jobs", type=int, default=2, help="runs trained side by side")
    p.add_argument("--threads", type=int, default=0,
                   help="torch threads per run, and of the scoring (0: cpu_count // jobs per "
                        "run, at least 1; torch's default for the scoring)")
    p.add_argument("--dataset", action="append", default=[], metavar="MODE=DIR",
                   help="the dataset of a mode (default: the embedded dataset of that mode, "
                   "generated on first use)")
    p.add_argument("--stale", choices=("stop", "retrain"), default="stop",
                   help="runs trained with other settings than their entry's now: stop "
                   "(default) or set them aside (seed<k>.stale-<time>) and retrain")
    p.add_argument("--dry-run", action="store_true", help="list the runs and their status only")
    p.add_argument("--eval-only", action="store_true", help="score and report, train nothing")
    p.add_argument("--eval-device", default="auto", help="device of the scoring (auto: CUDA "
                   "when available)")
    p.add_argument("--curves", default=str(REPO / "docs" / "learning_curves.png"),
                   help="learning-curves plot")
    p.add_argument("--figure", default=str(REPO / "docs" / "results.png"),
                   help="decomposition figure")
    p.add_argument("--figure-mode", help="mode of the figure's runs (default: first of --modes)")
    p.add_argument("--no-pictures", action="store_true", help="no plot, no figure")
    p.add_argument("--kitti", help="a KITTI folder (image_2/, velodyne/, calib/): also "
                   "decompose two real frames (--kitti-figure; not for the repository)")
    p.add_argument("--kitti-ids", help="comma-separated KITTI frame ids (default: the first two)")
    p.add_argument("--kitti-figure", default=str(REPO / "docs" / "results_kitti.png"))
    p.add_argument("overrides", nargs="*", help="key=value overrides passed to every recipe")
    return p


def _roots(modes: list[str], given: dict[str, Path], create: bool) -> dict[str, Path]:
    from liet.data import ensure_synthetic_dataset
    from liet.data.synthetic.generate import default_dataset_root

    out = {}
    for mode in modes:
        if mode in given:
            out[mode] = given[mode]
        elif create:
            out[mode] = Path(ensure_synthetic_dataset(lidar=mode))
        else:
            out[mode] = Path(default_dataset_root(lidar=mode))
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    p = build_parser()
    args = p.parse_args(argv)
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

    from benchmarks import _study_report as report
    from benchmarks import _study_runs as runs_mod
    from benchmarks import _study_scores as scores_mod

    try:
        entries = select_entries(args.only, args.groups)
        modes = _modes(args.modes)
        ablation_modes = _modes(args.ablation_modes) if args.ablation_modes else modes[:1]
        seeds = parse_seeds(args.seeds)
        ablation_seeds = parse_seeds(args.ablation_seeds, "--ablation-seeds")
        given = _datasets(args.dataset)
    except ValueError as e:
        p.error(str(e))
    if not entries or not modes:
        p.error("nothing selected (check --only / --groups / --modes)")
    out = Path(args.out).resolve()
    runs = runs_mod.plan(entries, out, modes, ablation_modes, seeds, ablation_seeds)
    table_modes = [m for m in dict.fromkeys([*modes, *ablation_modes,
                                             *(r.mode for r in runs if r.mode != ANY_MODE)])]
    eval_every = args.eval_every or max(1, args.iters // 8)
    minutes = args.minutes or None
    status = {r.key: runs_mod.run_status(r, args.iters, minutes, args.overrides) for r in runs}

    if args.dry_run:
        roots = _roots(table_modes, given, create=False)
        for mode, root in roots.items():
            there = "exists" if (root / "VERSION.json").is_file() else "generated on first use"
            print(f"[dataset] {mode}: {root} ({there})")
        for r in runs:
            cmd = runs_mod.train_command(r, args.iters, minutes, args.threads or max(
                1, (os.cpu_count() or 1) // max(1, args.jobs)), eval_every, args.overrides, given)
            print(f"[{status[r.key]:>6}] {r.key}: {shlex.join(cmd[1:])}")
        counts = {s: list(status.values()).count(s) for s in dict.fromkeys(status.values())}
        print(f"[study] {len(runs)} runs in {out}: " +
              ", ".join(f"{n} {s}" for s, n in counts.items()))
        return 0

    stale = [r for r in runs if status[r.key] == "stale"]
    if stale and args.eval_only:  # trained with other settings: not this entry's numbers
        print("[study] not reported (stale: trained with other settings than their entries' "
              "now): " + ", ".join(r.key for r in stale), flush=True)
        runs = [r for r in runs if status[r.key] != "stale"]
    elif stale:
        if args.stale == "stop":
            raise SystemExit(
                "these runs were trained with other settings than their entries' now:\n  " +
                "\n  ".join(str(r.run_dir) for r in stale) +
                "\nremove them, or rerun with --stale retrain to set them aside and retrain")
        for r in stale:
            print(f"[{r.key}] stale: moved to {runs_mod.set_aside(r)}", flush=True)
            status[r.key] = "new"

    roots = _roots(table_modes, given, create=True)
    failed: list = []
    if not args.eval_only:
        todo = [r for r in runs if status[r.key] != "done"]
        for r in runs:
            if status[r.key] == "done":
                print(f"[{r.key}] finished before: reusing it", flush=True)
        try:
            failed = runs_mod.train_runs(todo, args.iters, minutes, eval_every, args.overrides,
                                         args.jobs, given, threads=args.threads or None,
                                         cwd=REPO)
        except KeyboardInterrupt:
            print("[study] stopped; rerun the same command to resume", flush=True)
            return 130

    from liet.runtime import resolve_device

    if args.threads:
        # The driver scores with --threads threads too. Beside other runs a larger team
        # waits for its preempted thread at every op: evaluate_model of one study checkpoint
        # took 262 s on two threads and 62 s on one, beside two one-thread training runs.
        import torch

        torch.set_num_threads(args.threads)
    device = str(resolve_device(args.eval_device))
    digests = {m: {"scenes": scores_mod.scene_digest(root), "lidar": scores_mod.lidar_digest(root)}
               for m, root in roots.items()}
    scores = scores_mod.score_runs(runs, roots, digests, device)
    baselines = scores_mod.score_baselines(out, roots, digests, device=device)
    lidar_fill = scores_mod.score_lidar_fill(out, roots, digests, device=device)
    summary = report.summarize(entries, runs, scores, table_modes)
    checks = report.run_checks(CHECKS, summary, baselines)
    notes = _notes(roots, digests, runs, modes) + _machine_notes(scores)
    if stale and args.eval_only:
        notes.append("Not reported (trained with other settings than their entries' now): " +
                     ", ".join(r.key for r in stale) + ".")
    command = "python benchmarks/reproduce.py" + (" " + shlex.join(argv) if argv else "")
    md, verdicts = report.render_markdown(
        command=command, modes=table_modes, entries=entries, runs=runs, summary=summary,
        baselines=baselines, lidar_fill=lidar_fill, checks=checks, notes=notes,
        lidar_path_entries={e.name for e in entries if e.method == "liet"})
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.md").write_text(md + "\n")
    payload = {
        "command": command, "modes": table_modes, "iters": args.iters, "eval_every": eval_every,
        "spread": "half the range (max - min) / 2 over seeds; std also given",
        "entries": {e.name: {"method": e.method, "overrides": list(e.overrides),
                             "group": e.group, "headline": e.headline,
                             "lidar_free": e.lidar_free} for e in entries},
        "datasets": {m: {"root": str(r), **digests[m]} for m, r in roots.items()},
        "runs": {r.key: scores.get(r.key) for r in runs},
        "baselines": baselines, "lidar_fill": lidar_fill, "summary": summary,
        "flatness": verdicts, "checks": checks, "notes": notes,
    }
    (out / "results.json").write_text(json.dumps(payload, indent=1, default=str))
    print(md)
    print(f"[study] {out / 'results.md'}, {out / 'results.json'}", flush=True)

    if not args.no_pictures:
        from benchmarks import _study_plots as plots

        first = modes[0]
        refs = {m: (f"retinex {v:.3f}", v) for m, _ in report.CURVE_METRICS
                if (v := report.score(baselines.get(first, {}).get("retinex", {}), m)) is not None}
        path = plots.learning_curves_png(Path(args.curves), [e for e in entries if e.headline],
                                         runs, modes, refs)
        print(f"[curves] {path or 'no learning curves yet'}", flush=True)
        fig_mode = args.figure_mode or first
        models = _figure_models(runs, fig_mode)
        if fig_mode not in roots:
            print(f"[figure] none: mode {fig_mode} is not in this study", flush=True)
        elif not models:
            print("[figure] none: no finished seed-0 run of " + ", ".join(FIGURE_ENTRIES),
                  flush=True)
        else:
            names = plots.most_shadowed(roots[fig_mode])
            path = plots.decomposition_figure(Path(args.figure), roots[fig_mode], names, models)
            print(f"[figure] {path} ({fig_mode}; scenes {', '.join(names)}; "
                  f"{path.stat().st_size / 1e6:.2f} MB)", flush=True)
        if args.kitti and models:
            _kitti_figure(Path(args.kitti), args.kitti_ids, out, Path(args.kitti_figure), models)
    if failed:
        print("[study] training failed for " + ", ".join(r.key for r in failed) +
              " (rerun the same command to resume them)", flush=True)
        return 1
    return 0


def _notes(roots, digests, runs, modes) -> list[str]:
    notes = []
    scenes = {d["scenes"] for d in digests.values()}
    if len(roots) < 2:
        pass
    elif len(scenes) == 1:
        notes.append("The datasets of " + ", ".join(f"`{m}`" for m in roots) + " hold the same "
                     "test images, ground truth and judgments (digest " + next(iter(scenes)) +
                     "): baselines and LiDAR-free runs are scored once.")
    else:
        notes.append("WARNING: the modes' datasets differ beyond lidar/ (scene digests " +
                     ", ".join(f"{m}: {d['scenes']}" for m, d in digests.items()) +
                     "): baselines are scored per dataset, LiDAR-free runs only on the "
                     "dataset they trained on.")
    for mode, root in roots.items():
        stamp = {}
        try:
            stamp = json.loads((root / "VERSION.json").read_text())
        except (OSError, json.JSONDecodeError):
            pass
        notes.append(f"`{mode}`: {root} (generator version {stamp.get('version', '?')}, "
                     f"LiDAR mode {(stamp.get('lidar') or {}).get('mode', '?')})")
    lidar_free = sorted({r.entry.name for r in runs if r.mode == ANY_MODE})
    if lidar_free:
        notes.append(f"LiDAR-free entries ({', '.join(lidar_free)}) trained on the "
                     f"`{modes[0]}` dataset.")
    return notes


def _machine_notes(scores: dict) -> list[str]:
    """Where the finished runs trained, and the machine's load average meanwhile."""
    hosts: dict[str, dict] = {}
    for r in scores.values():
        t = r.get("train") or {}
        m = t.get("machine") or {}
        h = hosts.setdefault(m.get("host", "?"), {"cpus": m.get("cpus"), "gpu": m.get("gpu"),
                                                  "cpu": m.get("cpu"), "load": [], "runs": 0,
                                                  "precision": {}})
        h["runs"] += 1
        p = t.get("precision") or "not recorded"
        h["precision"][p] = h["precision"].get(p, 0) + 1
        h["load"] += [x[0] for x in (t.get("load_start"), t.get("load_end")) if x]
    notes = []
    for host, h in hosts.items():
        load = (f"; 1-min load average {min(h['load']):.1f}-{max(h['load']):.1f} at the runs' "
                "starts and ends" if h["load"] else "")
        what = ", ".join(x for x in (h["cpu"], f"{h['cpus']} CPUs", h["gpu"]) if x)
        prec = ", ".join(f"{n} {p}" for p, n in sorted(h["precision"].items()))
        notes.append(f"Machine `{host}` ({what}): {h['runs']} runs (precision: {prec}){load}.")
    return notes


def _figure_models(runs, mode: str) -> dict:
    """Seed 0 of each figure entry in ``mode`` (LiDAR-free: ``any``), finished ones only."""
    import liet
    from benchmarks._study_runs import read_done
    from benchmarks._study_scores import checkpoint_of

    models = {}
    for name in FIGURE_ENTRIES:
        for r in runs:
            if (r.entry.name == name and r.seed == 0 and r.mode in (mode, ANY_MODE)
                    and read_done(r.run_dir) is not None):
                models[name] = liet.load_model(checkpoint_of(r.run_dir))
                break
    return models


def _kitti_figure(root: Path, ids: str | None, out: Path, path: Path, models: dict) -> None:
    from benchmarks._study_plots import decomposition_figure
    from liet.data.kitti import prepare_kitti

    frames = ([i.strip() for i in ids.split(",") if i.strip()] if ids else
              sorted(p.stem for p in (root / "velodyne").glob("*.bin"))[:2])
    prepared = out / "kitti"
    prepare_kitti(root, prepared, frames)
    decomposition_figure(path, prepared, frames, models, ground_truth=False,
                         max_bytes=4_000_000)
    print(f"[figure] {path}: KITTI frames {', '.join(frames)}. KITTI's licence is "
          "non-commercial: keep this file out of the repository.", flush=True)


if __name__ == "__main__":
    sys.exit(main())
