"""Tables and files of evaluation results: one row per model.

``results`` is ``{model name: figures}`` with the figures of :func:`liet.eval.evaluate`.

Example:
    >>> print(format_table({"retinex": {"whdr": 0.187, "f_score": 0.469}}))
    model    f_score  whdr
    -------  -------  ------
    retinex  0.4690   0.1870
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["format_table", "default_columns", "write_json", "write_csv"]

# Per judgment set, in the order of LIET's Table 1, then the extras.
_SET_METRICS = ("f_score", "whdr", "precision", "recall", "whdr_per_image", "whdr_shadow_edge")
_DENSE_METRICS = (
    "si_mse_albedo",
    "si_lmse_albedo",
    "dssim_albedo",
    "shadow_leakage",
    "si_mse_shade",
    "si_lmse_shade",
    "dssim_shade",
)
_SET_ORDER = ("", "balanced/", "all/")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def default_columns(results: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """The compact column set present in ``results``: per set (unprefixed, ``balanced/``,
    ``all/``, then any other prefix) F, WHDR, P, R, per-image WHDR, shadow-edge WHDR;
    then the dense metrics."""
    keys: set[str] = set()
    for r in results.values():
        keys.update(k for k, v in r.items() if _is_number(v))
    prefixes = list(_SET_ORDER)
    for k in sorted(keys):
        if "/" in k:
            p = k.rsplit("/", 1)[0] + "/"
            if p not in prefixes:
                prefixes.append(p)
    cols = [p + m for p in prefixes for m in _SET_METRICS if p + m in keys]
    cols += [m for m in _DENSE_METRICS if m in keys]
    return cols


def _fmt(v: Any, digits: int) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.{digits}f}"
    return str(v)


def format_table(
    results: Mapping[str, Mapping[str, Any]],
    columns: Sequence[str] | None = None,
    digits: int = 4,
) -> str:
    """A plain-text table, rows = models, columns = figures.

    Args:
        results: ``{model name: figures}``.
        columns: the keys to show; default :func:`default_columns`.
        digits: decimals of float figures.
    """
    cols = list(columns) if columns is not None else default_columns(results)
    header = ["model", *cols]
    rows = [[str(name), *(_fmt(r.get(c), digits) for c in cols)] for name, r in results.items()]
    widths = [
        max(len(header[i]), *(len(row[i]) for row in rows)) if rows else len(header[i])
        for i in range(len(header))
    ]
    lines = [
        "  ".join(h.ljust(w) for h, w in zip(header, widths)).rstrip(),
        "  ".join("-" * w for w in widths),
    ]
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in rows]
    return "\n".join(lines)


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, Mapping):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def _write_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` under a temporary name, then rename it into place (no partial file)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.part")
    try:
        tmp.write_text(text, encoding="utf-8", newline="")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json(results: Mapping[str, Mapping[str, Any]], path: str | os.PathLike) -> None:
    """Write all figures as JSON (``{model: {key: value}}``; NaN written as ``null``)."""
    _write_atomic(path, json.dumps(_clean(results), indent=2, sort_keys=False) + "\n")


def write_csv(results: Mapping[str, Mapping[str, Any]], path: str | os.PathLike) -> None:
    """Write the numeric figures as CSV: a ``model`` column, then every numeric key
    (in first-seen order); absent values are empty cells."""
    keys: list[str] = []
    for r in results.values():
        keys += [k for k, v in r.items() if _is_number(v) and k not in keys]
    buf = io.StringIO()
    out = csv.writer(buf)
    out.writerow(["model", *keys])
    for name, r in results.items():
        out.writerow([name, *("" if r.get(k) is None else r.get(k) for k in keys)])
    _write_atomic(path, buf.getvalue())
