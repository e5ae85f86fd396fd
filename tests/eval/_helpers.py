"""Small builders shared by the evaluation tests."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

HEADER = ["FileName", "Ax", "Ay", "Bx", "By", "darker", "weight"]


def write_ntt_csv(path: Path, rows: list[tuple]) -> Path:
    """Write ``rows`` = (name, Ax=row, Ay=col, Bx=row, By=col, darker, weight) as NTT-IID CSV."""
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(HEADER)
        for r in rows:
            out.writerow(r)
    return path


def random_rows(rng: np.random.Generator, names: list[str], n: int, size=(500, 600)) -> list[tuple]:
    """Random NTT-IID rows with E-heavy labels and some zero / -0.0 weights."""
    rows = []
    for _ in range(n):
        name = names[rng.integers(len(names))]
        ax, bx = rng.integers(12, size[0] - 12, 2)
        ay, by = rng.integers(12, size[1] - 12, 2)
        label = rng.choice(["A", "B", "E", "E", "E"])
        weight = float(np.round(rng.random(), 2))
        if rng.random() < 0.1:
            weight = rng.choice(["-0.0", "0.0", "0"])
        rows.append((name, ax, ay, bx, by, label, weight))
    return rows


def derived_rows(albedo_gray: np.ndarray, name: str, rng, n: int, delta: float = 0.10):
    """Judgments labelled by the WHDR rule from a ground-truth gray albedo (H, W)."""
    h, w = albedo_gray.shape
    rows = []
    for _ in range(n):
        (ax, bx), (ay, by) = rng.integers(0, h, 2), rng.integers(0, w, 2)
        l1, l2 = albedo_gray[ax, ay], albedo_gray[bx, by]
        label = "A" if l2 / l1 > 1 + delta else "B" if l1 / l2 > 1 + delta else "E"
        rows.append((name, ax, ay, bx, by, label, round(float(rng.random()) + 0.01, 3)))
    return rows
