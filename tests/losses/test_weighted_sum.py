import pytest
import torch

from liet.losses import MaskedL1Loss, WeightedSum
from liet.losses.functional import masked_l1_loss, weighted_sum


def test_total_and_unweighted_detached_logs():
    x = torch.tensor(2.0, requires_grad=True)
    objective = WeightedSum({"img": 100, "phy": 10.0, "kld": 0.5})
    total, logs = objective({"img": x * 0.01, "phy": x.square(), "kld": torch.tensor(4.0)})
    assert total.item() == pytest.approx(100 * 0.02 + 10 * 4 + 0.5 * 4)
    assert list(logs) == ["img", "phy", "kld"]
    assert logs["img"].item() == pytest.approx(0.02) and logs["phy"].item() == 4.0
    assert all(not v.requires_grad for v in logs.values())
    total.backward()
    assert x.grad.item() == pytest.approx(100 * 0.01 + 10 * 2 * 2.0)


def test_active_is_the_switch_and_zero_weight_terms_may_be_missing():
    objective = WeightedSum({"img": 1.0, "aa": 0.0, "vgg": 0})
    assert objective.active("img") and not objective.active("aa") and not objective.active("vgg")
    assert not objective.active("unknown") and objective.active_terms == ("img",)
    total, logs = objective({"img": torch.tensor(3.0)})
    assert total.item() == 3.0 and list(logs) == ["img"]
    total, logs = objective({"img": torch.tensor(3.0), "aa": torch.tensor(float("nan"))})
    assert total.item() == 3.0 and list(logs) == ["img"]  # a zero-weight term is ignored


def test_all_zero_gives_a_zero_tensor():
    total, logs = weighted_sum({"a": 0.0}, {})
    assert torch.equal(total, torch.tensor(0.0)) and logs == {}


def test_unknown_and_missing_names_are_named():
    objective = WeightedSum({"img": 1.0, "phy": 2.0, "aa": 0.0})
    with pytest.raises(ValueError, match=r"without a weight: \['sty'\]"):
        objective({"img": torch.tensor(1.0), "phy": torch.tensor(1.0), "sty": torch.tensor(1.0)})
    with pytest.raises(ValueError, match=r"missing terms with non-zero weight: \['phy'\]"):
        objective({"img": torch.tensor(1.0)})


def test_bad_terms_and_weights():
    with pytest.raises(ValueError, match=r"term 'a' must be a scalar, got shape \(2,\)"):
        weighted_sum({"a": 1.0}, {"a": torch.ones(2)})
    with pytest.raises(TypeError, match=r"term 'a' must be a tensor, got function .*active"):
        weighted_sum({"a": 1.0}, {"a": lambda: torch.tensor(1.0)})
    with pytest.raises(TypeError, match="term 'a' must be a tensor, got float"):
        weighted_sum({"a": 1.0}, {"a": 1.0})
    with pytest.raises(ValueError, match="finite"):
        WeightedSum({"a": float("nan")})
    with pytest.raises(TypeError, match="number"):
        WeightedSum({"a": "1"})
    with pytest.raises(TypeError, match="number"):
        WeightedSum({"a": True})
    with pytest.raises(TypeError, match="non-empty strings"):
        WeightedSum({"": 1.0})


def test_one_element_terms_become_scalars_and_weights_are_a_copy():
    objective = WeightedSum({"a": 2.0})
    total, logs = objective({"a": torch.tensor([[1.5]])})
    assert total.shape == () and logs["a"].shape == ()
    objective.weights["a"] = 0.0
    assert objective.weights == {"a": 2.0}
    assert "a=2" in repr(objective)


def test_masked_l1_is_the_mean_over_the_masked_pixels():
    pred = torch.rand(2, 3, 4, 5, requires_grad=True)
    target = torch.rand(2, 3, 4, 5)
    mask = (torch.rand(2, 1, 4, 5) > 0.5).float()
    expected = ((pred - target).abs() * mask).sum() / (mask.sum() * 3)
    torch.testing.assert_close(masked_l1_loss(pred, target, mask), expected)
    torch.testing.assert_close(MaskedL1Loss()(pred, target, mask.bool()), expected)
    assert torch.equal(MaskedL1Loss("none")(pred, target, mask), (pred - target).abs() * mask)
    empty = MaskedL1Loss()(pred, target, torch.zeros(2, 1, 4, 5))
    empty.backward()
    assert empty.item() == 0.0 and torch.count_nonzero(pred.grad) == 0
    with pytest.raises(ValueError, match="mask must have 1 or 3 channels"):
        masked_l1_loss(pred, target, torch.ones(2, 2, 4, 5))
    with pytest.raises(ValueError, match="prediction"):
        masked_l1_loss(pred[0], target[0], mask[0])
