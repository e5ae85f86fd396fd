"""Reflectance judgments drawn from a rendered scene's ground-truth albedo.

Points are sampled away from material edges, the image border and the sky; nearby points
are paired and labelled with the WHDR ratio rule (docs/evaluation.md) on the linear albedo
gray level ``l = mean_c(albedo)``, delta 0.10: ``A`` (point A darker) if ``l_B / l_A > 1.1``,
``B`` if ``l_A / l_B > 1.1``, else ``E``. A pair is kept only if its label is clear: the
same under the linear albedo, the stored 8-bit albedo decoded with gamma 2.2 and decoded
as sRGB, and its ratio not within 3 % of the threshold. The weight in [0.5, 1] grows with
the distance of the ratio from the threshold.

Besides these "natural" pairs, "shadow" pairs join two points of the same material with
one in a cast shadow and one lit (label E): they test whether an albedo still holds the
shadows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["DELTA", "Judgment", "judge", "sample_judgments", "whdr_label"]

#: The WHDR threshold.
DELTA = 0.10
_MARGIN = 1.03


@dataclass(frozen=True)
class Judgment:
    """One pair: A = (ax row, ay column), B likewise; ``darker`` in {"A", "B", "E"}."""

    ax: int
    ay: int
    bx: int
    by: int
    darker: str
    weight: float
    shadow_pair: bool = False


def whdr_label(l_a: np.ndarray, l_b: np.ndarray, delta: float = DELTA) -> np.ndarray:
    """The WHDR rule on gray levels: array of "A" / "B" / "E" (A = point A darker)."""
    l_a = np.maximum(np.asarray(l_a, np.float64), 1e-10)
    l_b = np.maximum(np.asarray(l_b, np.float64), 1e-10)
    return np.where(l_b / l_a > 1 + delta, "A", np.where(l_a / l_b > 1 + delta, "B", "E"))


def _decodings(albedo: np.ndarray, stored: np.ndarray) -> list[np.ndarray]:
    """Gray levels (H, W) of the linear albedo and two decodings of its 8-bit file."""
    s = stored.astype(np.float64) / 255.0
    srgb = np.where(s <= 0.04045, s / 12.92, ((s + 0.055) / 1.055) ** 2.4)
    return [albedo.astype(np.float64).mean(2), (s**2.2).mean(2), srgb.mean(2)]


def judge(
    grays: list[np.ndarray], a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Label pairs (a, b: (N, 2) row/col) -> (labels, weights, keep) with the clarity rules."""
    ratios = []
    labels = []
    for g in grays:
        la, lb = g[a[:, 0], a[:, 1]], g[b[:, 0], b[:, 1]]
        labels.append(whdr_label(la, lb))
        ratios.append(np.maximum(la, lb) / np.maximum(np.minimum(la, lb), 1e-10))
    keep = np.ones(len(a), bool)
    for lab in labels[1:]:
        keep &= lab == labels[0]
    thr = 1 + DELTA
    for r in ratios:
        keep &= (r < thr / _MARGIN) | (r > thr * _MARGIN)
    dist = np.abs(np.log(ratios[0]) - math.log(thr)) / math.log(thr)
    weights = np.round(np.clip(0.5 + 0.5 * dist, 0.5, 1.0), 2)
    return labels[0], weights, keep


def _interior(region: np.ndarray, min_dist: float) -> np.ndarray:
    """Pixels at least ``min_dist`` from a change of ``region`` (4-neighbourhood)."""
    edge = np.zeros(region.shape, bool)
    edge[:-1] |= region[:-1] != region[1:]
    edge[1:] |= region[:-1] != region[1:]
    edge[:, :-1] |= region[:, :-1] != region[:, 1:]
    edge[:, 1:] |= region[:, :-1] != region[:, 1:]
    dist = cv2.distanceTransform(np.where(edge, 0, 255).astype(np.uint8), cv2.DIST_L2, 3)
    return dist >= min_dist


def _spread_points(
    rng: np.random.Generator, cand: np.ndarray, n: int, min_sep: float, weights: np.ndarray
) -> np.ndarray:
    """Pick up to ``n`` of the (M, 2) candidates, at least ``min_sep`` apart.

    Candidates are tried in a random order drawn with probabilities ``weights``.
    """
    if len(cand) == 0:
        return cand
    k = min(len(cand), max(4 * n, 64))
    order = rng.choice(len(cand), size=k, replace=False, p=weights / weights.sum())
    pts = cand[order].astype(np.float64)
    chosen = np.zeros((n, 2))
    count = 0
    for p in pts:
        if count and (((chosen[:count] - p) ** 2).sum(1) < min_sep**2).any():
            continue
        chosen[count] = p
        count += 1
        if count >= n:
            break
    return chosen[:count].astype(np.int64)


def sample_judgments(
    rng: np.random.Generator,
    albedo: np.ndarray,
    stored_albedo: np.ndarray,
    material: np.ndarray,
    sky: np.ndarray,
    shadow: np.ndarray,
    lit: np.ndarray,
    n_points: int | None = None,
    n_shadow: int | None = None,
) -> list[Judgment]:
    """Draw judgments for one image.

    Args:
        rng: random generator.
        albedo: (H, W, 3) linear ground-truth albedo in [0, 1].
        stored_albedo: (H, W, 3) uint8, the albedo as written to disk (gamma 2.2).
        material: (H, W) int material index; its changes are the material edges.
        sky, shadow, lit: (H, W) bool masks (cast shadow; lit = facing the sun and visible).
        n_points: points for the natural pairs (default: about 1 per 1,600 pixels).
        n_shadow: shadow-straddling pairs to try (default: n_points // 4).

    Returns:
        natural pairs (each point joined to up to 3 neighbours within 25 % of the
        smaller image side), then shadow pairs (label E).
    """
    h, w = material.shape
    side = min(h, w)
    n_points = n_points if n_points is not None else max(12, h * w // 1600)
    n_shadow = n_shadow if n_shadow is not None else max(3, n_points // 4)
    edge_dist = max(2.5, side * 0.015)
    border = max(2, int(round(side * 0.025)))
    interior = _interior(material, edge_dist) & ~sky
    frame = np.zeros((h, w), bool)
    frame[border : h - border, border : w - border] = True
    interior &= frame
    grays = _decodings(albedo, stored_albedo)
    out: list[Judgment] = []

    # natural pairs
    cand = np.argwhere(interior)
    # favour small regions a little (weight area ** -0.25), so that pairs cross materials
    # often enough; the set stays E-heavy like human annotations of street scenes
    cand_mat = material[cand[:, 0], cand[:, 1]]
    _, inverse, counts = np.unique(cand_mat, return_inverse=True, return_counts=True)
    pts = _spread_points(rng, cand, n_points, side * 0.04, counts[inverse] ** -0.25)
    radius = side * 0.25
    pairs: set[tuple[int, int]] = set()
    for i in range(len(pts)):
        d = np.hypot(*(pts - pts[i]).T)
        d[i] = np.inf
        for j in np.argsort(d)[:3]:
            if d[j] <= radius:
                pairs.add((min(i, j), max(i, j)))
    if pairs:
        idx = np.asarray(sorted(pairs), np.int64)
        a, b = pts[idx[:, 0]], pts[idx[:, 1]]
        swap = rng.random(len(a)) < 0.5
        a, b = np.where(swap[:, None], b, a), np.where(swap[:, None], a, b)
        labels, weights, keep = judge(grays, a, b)
        for k in np.flatnonzero(keep):
            out.append(
                Judgment(
                    int(a[k, 0]),
                    int(a[k, 1]),
                    int(b[k, 0]),
                    int(b[k, 1]),
                    str(labels[k]),
                    float(weights[k]),
                )
            )

    # shadow-straddling pairs: same material, one in cast shadow, one lit, both away from
    # the shadow edge
    sh_edge = max(2.0, side * 0.01)
    sh_in = interior & _interior(shadow.astype(np.int8), sh_edge) & shadow
    sh_out = interior & _interior(shadow.astype(np.int8), sh_edge) & lit & ~shadow
    in_pts = np.argwhere(sh_in)
    out_pts = np.argwhere(sh_out)
    if len(in_pts) and len(out_pts):
        out_mat = material[out_pts[:, 0], out_pts[:, 1]]
        a_list, b_list = [], []
        for k in rng.permutation(len(in_pts))[: n_shadow * 4]:
            p = in_pts[k]
            same = out_pts[out_mat == material[p[0], p[1]]]
            if len(same) == 0:
                continue
            d = np.hypot(*(same - p).T)
            near = same[(d <= radius) & (d >= side * 0.02)]
            if len(near) == 0:
                continue
            a_list.append(p)
            b_list.append(near[rng.integers(len(near))])
            if len(a_list) >= n_shadow * 2:
                break
        if a_list:
            a, b = np.asarray(a_list), np.asarray(b_list)
            swap = rng.random(len(a)) < 0.5
            a, b = np.where(swap[:, None], b, a), np.where(swap[:, None], a, b)
            labels, weights, keep = judge(grays, a, b)
            keep &= labels == "E"
            for k in np.flatnonzero(keep)[:n_shadow]:
                out.append(
                    Judgment(
                        int(a[k, 0]),
                        int(a[k, 1]),
                        int(b[k, 0]),
                        int(b[k, 1]),
                        "E",
                        float(weights[k]),
                        True,
                    )
                )
    return out
