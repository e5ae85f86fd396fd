"""The study's numbers and tables: mean +- spread over seeds, learning curves and their
flatness, the decisive checks, and ``results.md`` / ``results.json`` (used by
``benchmarks/reproduce.py``).

Conventions (stated in ``results.md`` too):

- *spread* is half the range over seeds, ``(max - min) / 2``; the standard deviation is in
  ``results.json``; ``n`` counts the finished seeds (``n/planned`` while some are missing);
- a curve is *flat* when the change of the seed-mean test WHDR over the last quarter of
  training (from the last evaluation at or before 3/4 of the final step to the final one)
  is smaller than the seed-to-seed spread at the final evaluation; with one seed there is
  no spread to compare with and the verdict says so;
- A beats B *beyond the seed spread* when A's worst seed is better than B's best seed
  (the ranges do not overlap); a baseline is one deterministic value.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks._study_runs import ANY_MODE, Entry, Run, read_done

__all__ = [
    "CURVE_METRICS",
    "Check",
    "METRICS",
    "check_verdict",
    "flatness",
    "format_stat",
    "read_curve",
    "render_markdown",
    "spread_stats",
    "summarize",
]

#: Table columns of every entry: (result key, label).
METRICS: list[tuple[str, str]] = [
    ("balanced/whdr", "WHDR balanced"),
    ("all/whdr", "WHDR all"),
    ("balanced/whdr_shadow_edge", "shadow-edge WHDR balanced"),
    ("all/whdr_shadow_edge", "shadow-edge WHDR all"),
    ("shadow_leakage", "leakage"),
    ("si_lmse_albedo", "si-LMSE R"),
    ("si_lmse_shade", "si-LMSE S"),
    ("balanced/f_score", "F balanced"),
]
#: Extra columns of entries with a LiDAR path (LIET): the LiDAR-path diagnostics.
LIDAR_METRICS: list[tuple[str, str]] = [
    ("lidar_path/rank_corr", "x_RL rank corr."),
    ("lidar_path/balanced/whdr", "x_RL WHDR balanced"),
    ("lidar_path/shadow_leakage", "x_RL leakage"),
]
#: IID-LI's densification module on held-out returns (:mod:`liet.eval.densifier`).
DENSIFIER_METRICS: list[tuple[str, str]] = [
    ("densifier/mae", "densifier MAE"),
    ("densifier/mae_nearest", "nearest-return MAE"),
    ("densifier/corr", "densifier corr."),
    ("densifier/corr_nearest", "nearest-return corr."),
]
#: The learning-curve figures (logged by the trainer at every test evaluation).
CURVE_METRICS: list[tuple[str, str]] = [
    ("balanced/whdr", "balanced WHDR"),
    ("balanced/whdr_shadow_edge", "shadow-edge WHDR (balanced)"),
]
#: Curves shown for LIET entries too (no flatness verdict): the LiDAR path during training.
LIDAR_CURVES: list[tuple[str, str]] = [
    ("lidar_path/rank_corr", "x_RL rank correlation with the intensity"),
    ("lidar_path/aa", "L_AA on the test split"),
]
SPREAD_NOTE = ("mean ± spread over seeds; spread = half the range (max − min) / 2 (the "
               "standard deviation is in results.json); n = finished seeds (of those planned)")


def score(result: Mapping[str, Any], key: str) -> float | None:
    """``result[key]`` as a finite float (``None`` when absent or NaN); scores logged
    before the balanced set got its name carry ``sampled/`` instead of ``balanced/``."""
    v = result.get(key)
    if v is None and "balanced/" in key:
        v = result.get(key.replace("balanced/", "sampled/", 1))
    if isinstance(v, str):
        try:
            v = float(v)
        except ValueError:
            return None
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        return None
    return float(v)


def spread_stats(values: Sequence[float]) -> dict[str, Any] | None:
    """Mean, spread (half the range), std (population), min, max, n of ``values``
    (``None`` for none)."""
    vals = [float(v) for v in values if v is not None and math.isfinite(v)]
    if not vals:
        return None
    mean = sum(vals) / len(vals)
    std = math.sqrt(sum((v - mean) ** 2 for v in vals) / len(vals))
    return {"mean": mean, "spread": (max(vals) - min(vals)) / 2, "std": std,
            "min": min(vals), "max": max(vals), "n": len(vals), "values": vals}


def format_stat(stat: Mapping[str, Any] | None, digits: int = 3) -> str:
    """``0.232 ± 0.012`` (one value: ``0.232``; none: ``–``)."""
    if stat is None:
        return "–"
    if stat["n"] == 1:
        return f"{stat['mean']:.{digits}f}"
    return f"{stat['mean']:.{digits}f} ± {stat['spread']:.{digits}f}"


# --------------------------------------------------------------------------- summaries
def _runs_of(runs: Sequence[Run], entry: str, mode: str) -> list[Run]:
    return [r for r in runs if r.entry.name == entry and r.mode in (mode, ANY_MODE)]


def summarize(entries: Sequence[Entry], runs: Sequence[Run], scores: Mapping[str, dict],
              modes: Sequence[str]) -> dict[str, dict[str, dict]]:
    """``{mode: {entry: summary}}``: each metric's :func:`spread_stats` over the entry's
    finished seeds in that mode (a LiDAR-free entry's runs count for every mode), the
    finished and planned counts and the training budget."""
    out: dict[str, dict[str, dict]] = {}
    for mode in modes:
        out[mode] = {}
        for entry in entries:
            mine = _runs_of(runs, entry.name, mode)
            if not mine:
                continue
            finished = [scores[r.key] for r in mine if r.key in scores]
            metrics = {}
            keys = {k for r in finished for k in r if k != "train"}
            for key in sorted(keys):
                stat = spread_stats([v for v in (score(r, key) for r in finished)
                                     if v is not None])
                if stat is not None:
                    metrics[key] = stat
            out[mode][entry.name] = {
                "metrics": metrics, "n": len(finished), "planned": len(mine),
                "mode": ANY_MODE if entry.lidar_free else mode,
                "budget": _budget([r["train"] for r in finished if "train" in r]),
            }
    return out


def _budget(trains: Sequence[Mapping[str, Any]]) -> dict[str, Any] | None:
    if not trains:
        return None
    steps = [t.get("steps") or 0 for t in trains]
    minutes = [t.get("seconds", 0.0) / 60 for t in trains]
    devices = sorted({str(t.get("device") or "?") for t in trains})
    hosts = sorted({str((t.get("machine") or {}).get("host", "?")) for t in trains})
    gpus = sorted({str((t.get("machine") or {}).get("gpu")) for t in trains
                   if (t.get("machine") or {}).get("gpu")})
    return {
        "steps_min": min(steps), "steps_max": max(steps),
        "iters": max(t.get("iters") or 0 for t in trains),
        "minutes_mean": sum(minutes) / len(minutes), "minutes_max": max(minutes),
        "devices": devices, "hosts": hosts, "gpus": gpus,
        "threads": sorted({t.get("threads") for t in trains if t.get("threads")}),
        "parallel_jobs": sorted({t.get("parallel_jobs") for t in trains
                                 if t.get("parallel_jobs")}),
        "load": [t.get("load_start") for t in trains] + [t.get("load_end") for t in trains],
    }


def format_budget(b: Mapping[str, Any] | None) -> str:
    """``1000 it, 17.7 min, cpu (1 thr x 2 jobs)`` (mean wall minutes over seeds)."""
    if not b:
        return "–"
    steps = (f"{b['steps_min']}" if b["steps_min"] == b["steps_max"]
             else f"{b['steps_min']}-{b['steps_max']}")
    cap = " (stopped by the time cap)" if b["iters"] and b["steps_min"] < b["iters"] else ""
    device = "/".join(b["devices"])
    if b["gpus"] and any(d.startswith("cuda") for d in b["devices"]):
        device += f" {'/'.join(b['gpus'])}"
    thr = "/".join(str(t) for t in b["threads"]) or "?"
    jobs = "/".join(str(j) for j in b["parallel_jobs"]) or "?"
    return (f"{steps} it{cap}, {b['minutes_mean']:.1f} min, {device} "
            f"({thr} thr × {jobs} jobs)")


# --------------------------------------------------------------------------- curves
def _eval_records(path: Path, stamp: tuple[int, int]) -> dict[int, dict[str, Any]]:
    """Every ``eval/*`` figure of a ``log.jsonl`` by step (the last value of a step logged
    again after a resume); cached per file state (``stamp``: size, mtime)."""
    key = (str(path), stamp)
    if key in _EVAL_CACHE:
        return _EVAL_CACHE[key]
    out: dict[int, dict[str, Any]] = {}
    with open(path) as f:
        for line in f:
            if '"eval/' not in line:
                continue  # the training-loss records: most of the file
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if not isinstance(rec, dict) or "step" not in rec:
                continue
            out.setdefault(int(rec["step"]), {}).update(
                {k[len("eval/"):]: v for k, v in rec.items() if k.startswith("eval/")})
    _EVAL_CACHE[key] = out
    return out


_EVAL_CACHE: dict[tuple[str, tuple[int, int]], dict[int, dict[str, Any]]] = {}


def read_curve(run_dir: Path, metrics: Sequence[str] = tuple(k for k, _ in CURVE_METRICS)
               ) -> dict[int, dict[str, float]]:
    """``{step: {metric: value}}`` of the run's test evaluations (``eval/<metric>`` in
    ``log.jsonl``; a step logged again after a resume keeps its last value)."""
    log = run_dir / "log.jsonl"
    curve: dict[int, dict[str, float]] = {}
    if not log.is_file():
        return curve
    st = log.stat()
    for step, rec in _eval_records(log, (st.st_size, st.st_mtime_ns)).items():
        for m in metrics:
            v = score(rec, m)
            if v is not None:
                curve.setdefault(step, {})[m] = v
    return curve


def curves_of(runs: Sequence[Run], entry: str, mode: str, metric: str
              ) -> list[dict[int, float]]:
    """One ``{step: value}`` per *finished* run (``DONE``) of ``entry`` in ``mode`` that
    logged ``metric``: the seeds the results tables count, so that a run still training does
    not enter the seed means or cut the steps the flatness verdict compares."""
    out = []
    for r in _runs_of(runs, entry, mode):
        if read_done(r.run_dir) is None:
            continue
        c = {s: v[metric] for s, v in read_curve(r.run_dir, (metric,)).items() if metric in v}
        if c:
            out.append(c)
    return out


def mean_curve(per_seed: Sequence[Mapping[int, float]]) -> dict[int, dict[str, float]]:
    """``{step: {mean, min, max, n}}`` over the seeds that evaluated at each step."""
    steps = sorted({s for c in per_seed for s in c})
    out = {}
    for s in steps:
        vals = [c[s] for c in per_seed if s in c]
        out[s] = {"mean": sum(vals) / len(vals), "min": min(vals), "max": max(vals),
                  "n": len(vals)}
    return out


def flatness(per_seed: Sequence[Mapping[int, float]]) -> dict[str, Any]:
    """The budget criterion on one entry's curves (module docstring).

    Uses the steps every seed evaluated at. Returns ``start`` / ``end`` steps, the seed
    means there, ``delta`` (end - start), ``spread`` (half the range over seeds at the
    end), ``n`` and ``verdict``: ``"flat"``, ``"still moving"``, ``"no spread (1 seed)"``
    or ``"too few evaluations"``.
    """
    per_seed = [c for c in per_seed if c]
    result: dict[str, Any] = {"n": len(per_seed), "verdict": "too few evaluations"}
    if not per_seed:
        return result
    common = sorted(set.intersection(*(set(c) for c in per_seed)))
    if len(common) < 2:
        return result
    end = common[-1]
    before = [s for s in common if s <= 0.75 * end]
    start = before[-1] if before else common[0]
    if start == end:
        return result
    mean_at = {s: sum(c[s] for c in per_seed) / len(per_seed) for s in (start, end)}
    finals = [c[end] for c in per_seed]
    spread = (max(finals) - min(finals)) / 2
    delta = mean_at[end] - mean_at[start]
    if len(per_seed) < 2:
        verdict = "no spread (1 seed)"
    else:
        verdict = "flat" if abs(delta) < spread else "still moving"
    result.update(start=start, end=end, start_mean=mean_at[start], end_mean=mean_at[end],
                  delta=delta, spread=spread, verdict=verdict)
    return result


# --------------------------------------------------------------------------- checks
#: How a metric's "better" is measured: a per-value transform where lower is better.
BETTER: dict[str, Callable[[float], float]] = {
    "lower": lambda v: v,
    "higher": lambda v: -v,
    "closer_to_1": lambda v: abs(v - 1.0),
}


@dataclass(frozen=True)
class Check:
    """A decisive comparison: entry ``a`` is better than ``b`` (an entry or a baseline)
    on ``metric``, ``better`` one of :data:`BETTER`; ``modes`` (``None``: every mode)."""

    title: str
    a: str
    b: str
    metric: str
    better: str = "lower"
    modes: tuple[str, ...] | None = None


def check_verdict(a: Sequence[float], b: Sequence[float], better: str = "lower"
                  ) -> dict[str, Any]:
    """Whether values ``a`` (one per seed) are better than ``b`` (module docstring):
    ``margin`` is the mean advantage of ``a`` in the transformed metric (> 0: a better)."""
    f = BETTER[better]
    if not a or not b:
        return {"verdict": "missing", "margin": None}
    ta, tb = [f(v) for v in a], [f(v) for v in b]
    margin = sum(tb) / len(tb) - sum(ta) / len(ta)
    one = len(a) < 2 and len(b) < 2
    if max(ta) < min(tb):
        verdict = "yes (one value each: no spread)" if one else "yes, beyond the seed spread"
    elif margin > 0:
        verdict = "yes, within the seed spread"
    elif max(tb) < min(ta):
        verdict = "no (one value each)" if one else "no, beyond the seed spread"
    else:
        verdict = "no, within the seed spread"
    return {"verdict": verdict, "margin": margin}


def run_checks(checks: Sequence[Check], summary: Mapping[str, Mapping[str, dict]],
               baselines: Mapping[str, Mapping[str, dict]]) -> list[dict[str, Any]]:
    """Each check in each of its modes, with the two sides' stats and the verdict
    (``"not in this study"`` when a side is neither a selected entry nor a baseline,
    ``"missing"`` when a side has no finished run yet)."""
    out = []
    for check in checks:
        for mode in check.modes or list(summary):
            if mode not in summary:
                continue
            known = set(summary[mode]) | set(baselines.get(mode) or {})
            absent = [n for n in (check.a, check.b) if n not in known]
            sides = []
            for name in (check.a, check.b):
                if name in summary[mode]:
                    stat = summary[mode][name]["metrics"].get(check.metric)
                else:
                    v = score((baselines.get(mode) or {}).get(name, {}), check.metric)
                    stat = spread_stats([v]) if v is not None else None
                sides.append(stat)
            a_vals = sides[0]["values"] if sides[0] else []
            b_vals = sides[1]["values"] if sides[1] else []
            verdict = check_verdict(a_vals, b_vals, check.better)
            if absent:
                verdict["verdict"] = f"not in this study ({', '.join(absent)})"
            out.append({"title": check.title, "mode": mode, "a": check.a, "b": check.b,
                        "metric": check.metric, "better": check.better,
                        "a_stat": sides[0], "b_stat": sides[1], **verdict})
    return out


# --------------------------------------------------------------------------- markdown
def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _n(s: Mapping[str, Any]) -> str:
    return str(s["n"]) if s["n"] == s["planned"] else f"{s['n']}/{s['planned']}"


def results_table(mode: str, entries: Sequence[Entry], summary: Mapping[str, dict],
                  baselines: Mapping[str, dict], lidar_fill: Mapping[str, Any] | None,
                  lidar_path_entries: set[str]) -> str:
    """The per-mode table: baselines, the LiDAR itself, then the entries by group."""
    heads = ["entry", "n", *(label for _, label in METRICS),
             *(label for _, label in LIDAR_METRICS), "LiDAR-fill WHDR balanced", "train budget"]
    lines = [_row(heads), "|" + "---|" * len(heads)]
    blank = ["–"] * len(LIDAR_METRICS)
    for name, r in baselines.items():
        where = r.get("scored_on")
        note = " ¹" if where is not None else ""
        cells = [format_stat(spread_stats([v]) if (v := score(r, k)) is not None else None)
                 for k, _ in METRICS]
        lines.append(_row([f"{name}{note}", "–", *cells, *blank, "–", "–"]))
    fill_whdr = score(lidar_fill or {}, "balanced/whdr")
    fill_cell = "–" if fill_whdr is None else f"{fill_whdr:.3f}"
    if lidar_fill:
        cells = [format_stat(spread_stats([v]) if (v := score(lidar_fill, k)) is not None
                             else None) for k, _ in METRICS]
        lines.append(_row([f"lidar_fill ({mode})", "–", *cells, *blank, fill_cell, "–"]))
    group = None
    for entry in entries:
        s = summary.get(entry.name)
        if s is None:
            continue
        if entry.group != group:
            group = entry.group
            lines.append(_row([f"*{group}*", *[""] * (len(heads) - 1)]))
        m = s["metrics"]
        cells = [format_stat(m.get(k)) for k, _ in METRICS]
        if entry.name in lidar_path_entries or any(k in m for k, _ in LIDAR_METRICS):
            lid = [format_stat(m.get(k), 2 if k.endswith("rank_corr") else 3)
                   for k, _ in LIDAR_METRICS] + [fill_cell]
        else:
            lid = blank + ["–"]
        name = entry.name + (" ²" if entry.lidar_free else "")
        lines.append(_row([name, _n(s), *cells, *lid, format_budget(s["budget"])]))
    return "\n".join(lines)


def densifier_table(entries: Sequence[Entry], summary: Mapping[str, dict]) -> str:
    """The densifier figures of the entries that have them (IID-LI's); empty when none. ``n``:
    the runs that have them (of those planned)."""
    heads = ["entry", "n", *(label for _, label in DENSIFIER_METRICS)]
    rows = [_row([e.name, _n({**s, "n": s["metrics"]["densifier/mae"]["n"]}),
                  *(format_stat(s["metrics"].get(k)) for k, _ in DENSIFIER_METRICS)])
            for e in entries if (s := summary.get(e.name)) and "densifier/mae" in s["metrics"]]
    return "\n".join([_row(heads), "|" + "---|" * len(heads), *rows]) if rows else ""


def curves_tables(mode: str, entries: Sequence[Entry], runs: Sequence[Run]
                  ) -> tuple[str, list[dict[str, Any]]]:
    """Markdown: for each curve metric, the seed-mean test figure at each evaluation, and
    the flatness verdicts; plus the verdicts as records."""
    parts, verdicts = [], []
    judged = {m for m, _ in CURVE_METRICS}
    for metric, label in [*CURVE_METRICS, *LIDAR_CURVES]:
        rows, steps_all = {}, set()
        for entry in entries:
            per_seed = curves_of(runs, entry.name, mode, metric)
            if not per_seed:
                continue
            mc = mean_curve(per_seed)
            rows[entry.name] = mc
            steps_all |= set(mc)
            if metric in judged:
                verdicts.append({"entry": entry.name, "mode": mode, "metric": metric,
                                 **flatness(per_seed)})
        if not rows:
            continue
        steps = sorted(steps_all)
        lines = [_row(["entry", *(f"it {s}" for s in steps)]), "|" + "---|" * (len(steps) + 1)]
        for name, mc in rows.items():
            digits = 4 if metric.endswith("/aa") else 3
            lines.append(_row([name, *(f"{mc[s]['mean']:.{digits}f}" if s in mc else "–"
                                       for s in steps)]))
        parts.append(f"{label}, seed mean at each test evaluation:\n\n" + "\n".join(lines))
    mine = [v for v in verdicts if v["mode"] == mode]
    if mine:
        lines = [_row(["entry", "figure", "n", "from it", "to it", "seed mean then → now",
                       "change", "seed spread", "verdict"]), "|" + "---|" * 9]
        for v in mine:
            label = dict(CURVE_METRICS)[v["metric"]]
            if "delta" in v:
                lines.append(_row([v["entry"], label, str(v["n"]), str(v["start"]),
                                   str(v["end"]), f"{v['start_mean']:.3f} → {v['end_mean']:.3f}",
                                   f"{v['delta']:+.3f}", f"{v['spread']:.3f}", v["verdict"]]))
            else:
                lines.append(_row([v["entry"], label, str(v["n"]), "–", "–", "–", "–", "–",
                                   v["verdict"]]))
        parts.append("Flatness over the last quarter of training (flat: |change| < seed "
                     "spread):\n\n" + "\n".join(lines))
    return "\n\n".join(parts), verdicts


def checks_table(results: Sequence[Mapping[str, Any]]) -> str:
    lines = [_row(["check", "mode", "A", "B", "metric", "A", "B", "margin", "verdict"]),
             "|" + "---|" * 9]
    for c in results:
        margin = "–" if c["margin"] is None else f"{c['margin']:+.3f}"
        lines.append(_row([c["title"], c["mode"], c["a"], c["b"], f"{c['metric']} "
                           f"({c['better'].replace('_', ' ')})", _stat_n(c["a_stat"]),
                           _stat_n(c["b_stat"]), margin, c["verdict"]]))
    return "\n".join(lines)


def _stat_n(stat: Mapping[str, Any] | None) -> str:
    if stat is None:
        return "–"
    return f"{format_stat(stat)} (n={stat['n']})"


def render_markdown(*, command: str, modes: Sequence[str], entries: Sequence[Entry],
                    runs: Sequence[Run], summary: Mapping[str, Mapping[str, dict]],
                    baselines: Mapping[str, Mapping[str, dict]],
                    lidar_fill: Mapping[str, Mapping[str, Any]],
                    checks: Sequence[Mapping[str, Any]], notes: Sequence[str] = (),
                    lidar_path_entries: set[str] = frozenset()) -> tuple[str, list[dict]]:
    """``results.md``'s text, and the flatness verdicts."""
    md = ["# The study: results on the embedded synthetic test split", "",
          f"Command: `{command}`", "", f"Numbers: {SPREAD_NOTE}.", "",
          "¹ The baselines ignore the LiDAR and the test images, ground truth and judgments "
          "are the same in every mode: each is scored once and shown for every mode. "
          "² LiDAR-free entries (USI3D) are trained once per seed (folder `any`) and shown "
          "for every mode. `lidar_fill`: the mode's LiDAR intensity itself as the albedo "
          "(each pixel from its nearest return).", "",
          "Which figure says whether shadows are removed: the shadow-edge WHDR (judgments "
          "straddling a cast-shadow edge) and the leakage (in-shadow / lit albedo ratio per "
          "material; 1 = no shadow left, the input image scores 0.5). The balanced WHDR "
          "alone does not: the input image as albedo scores well there.", ""]
    md += [f"- {n}" for n in notes]
    if notes:
        md.append("")
    verdicts: list[dict] = []
    for mode in modes:
        md += [f"## Sensor mode `{mode}`", "",
               results_table(mode, entries, summary.get(mode, {}), baselines.get(mode, {}),
                             lidar_fill.get(mode), lidar_path_entries), ""]
        dens = densifier_table(entries, summary.get(mode, {}))
        if dens:
            md += [f"### IID-LI's densification module (`{mode}`)", "",
                   "On the test split, a fifth of each image's returns hidden from the module "
                   "(seeded): its mean absolute error and correlation there, against each "
                   "hidden return filled from its nearest kept one (`liet.eval.densifier`).",
                   "", dens, ""]
        text, v = curves_tables(mode, entries, runs)
        verdicts += v
        if text:
            md += [f"### Learning curves (`{mode}`)", "", text, ""]
    md += ["## Decisive checks", "",
           "A beats B *beyond the seed spread* when A's worst seed is better than B's best.",
           "", checks_table(checks), ""]
    return "\n".join(md), verdicts
