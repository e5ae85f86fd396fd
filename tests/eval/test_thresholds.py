"""fit_threshold: the Retinex baselines' thresholds fitted to judgments."""

from __future__ import annotations

from liet.eval import fit_threshold
from liet.models.baselines import COLOR_RETINEX_GRID, RETINEX_GRID
from tests.models.test_baselines import _region_judgments, _scene


def test_fit_threshold_picks_the_lowest_whdr():
    image, gray, _ = _scene()
    judgments = _region_judgments(gray)
    grid = (0.0, 0.1, 1e9)
    fit = fit_threshold("retinex", {"s": image[0]}, judgments, grid)
    values = [v for _, v in fit.scores]
    assert [o["threshold"] for o, _ in fit.scores] == list(grid)
    assert fit.whdr == min(values) == 0.0
    assert fit.overrides == {"threshold": 0.1}
    assert values[2] > 0  # a constant albedo calls every unequal pair wrong
    fit_c = fit_threshold(
        "color_retinex",
        {"s": image[0].permute(1, 2, 0).numpy()},
        judgments,
        [(0.1, 0.05), {"threshold": 1e9, "color_threshold": 1e9}],
    )
    assert fit_c.overrides == {"threshold": 0.1, "color_threshold": 0.05}
    assert len(RETINEX_GRID) > 3 and all(len(p) == 2 for p in COLOR_RETINEX_GRID)
