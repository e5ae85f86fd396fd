"""The adversarial terms split by translation, and the warning for a discriminator that wins."""

from __future__ import annotations

import pytest
import torch

from liet.losses import AdversarialLoss
from liet.train.objectives import LIETObjective
from liet.train.trainer import DISCRIMINATOR_WINS_BELOW
from tests.train._helpers import train_tiny_liet


@pytest.mark.parametrize(("mode", "per_scale"), [("lsgan", 0.5), ("nsgan", 1.3862944)])
def test_undecided_is_the_best_constant_discriminator(mode, per_scale):
    """An undecided discriminator gives real and fake the same score; the best such score
    (0.5 for LSGAN, logit 0 for NSGAN) minimises the D loss, and ``undecided`` is it."""
    gan = AdversarialLoss(mode)
    outputs = [torch.zeros(1, 1, 4, 4)] * 3
    assert gan.undecided(outputs) == pytest.approx(3 * per_scale)
    best = 0.5 if mode == "lsgan" else 0.0
    constant = [torch.full((1, 1, 4, 4), best)] * 3
    assert gan.discriminator(constant, constant).item() == pytest.approx(gan.undecided(outputs))
    for other in (best - 0.2, best + 0.3):  # any other constant does worse
        c = [torch.full((1, 1, 4, 4), other)] * 3
        assert gan.discriminator(c, c).item() > gan.undecided(outputs)


def _train(tiny_data, tmp_path, monkeypatch, winning: str | None):
    """Ten logged LIET steps (``winning``: a translation whose D part is forced to ~0):
    their log records, the warning lines, the objective's undecided D loss."""
    if winning is not None:
        original = LIETObjective.discriminator_terms

        def d_wins(self, model, batch):
            terms = original(self, model, batch)
            self._adv_parts["d"][winning] = torch.tensor(0.01)
            return terms

        monkeypatch.setattr(LIETObjective, "discriminator_terms", d_wins)
    records, lines, trainer = train_tiny_liet(tiny_data, tmp_path / "run", monkeypatch)
    return ([r for r in records if "d/adv" in r], [x for x in lines if "is winning" in x],
            trainer.objective.undecided_d_adv)


def test_the_parts_are_logged_and_sum_to_the_terms(tiny_data, tmp_path, monkeypatch):
    records, warnings, undecided = _train(tiny_data, tmp_path, monkeypatch, None)
    assert len(records) == 10
    assert undecided == pytest.approx(1.5)  # LSGAN, 3 scales
    for r in records:
        d = {k: v for k, v in r.items() if k.startswith("diag/d_adv/")}
        g = {k: v for k, v in r.items() if k.startswith("diag/g_adv/")}
        assert {k.rsplit("/", 1)[1] for k in d} == {"RI", "RL", "SI", "SL", "LI", "IL"}
        assert sum(d.values()) == pytest.approx(r["d/adv"], rel=1e-4)
        assert sum(g.values()) == pytest.approx(r["g/adv"], rel=1e-4)
        # at the start no discriminator is anywhere near winning
        assert min(d.values()) > DISCRIMINATOR_WINS_BELOW * undecided
    assert warnings == []


def test_a_winning_discriminator_is_named_once(tiny_data, tmp_path, monkeypatch):
    """D_R scoring x_RL perfectly for 10 logs: one line naming D_R, x_RL, the figure and its
    share of the undecided value, and none for the five balanced translations."""
    records, warnings, _ = _train(tiny_data, tmp_path, monkeypatch, "RL")
    assert all(r["diag/d_adv/RL"] == pytest.approx(0.01) for r in records)
    assert len(warnings) == 1
    line = warnings[0]
    assert "step 10" in line and "D_R is winning against x_RL" in line
    assert "diag/d_adv/RL 0.01" in line and "1%" in line
