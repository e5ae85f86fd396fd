import pytest
import torch

from liet.losses import WeightedSum
from liet.losses.functional import weighted_sum


def never_called() -> torch.Tensor:
    raise AssertionError("a zero-weight term was evaluated")


def test_total_and_unweighted_detached_logs():
    x = torch.tensor(2.0, requires_grad=True)
    objective = WeightedSum({"img": 100, "phy": 10.0, "kld": 0.5})
    total, logs = objective(
        {"img": lambda: x * 0.01, "phy": lambda: x.square(), "kld": torch.tensor(4.0)}
    )
    assert total.item() == pytest.approx(100 * 0.02 + 10 * 4 + 0.5 * 4)
    assert list(logs) == ["img", "phy", "kld"]
    assert logs["img"].item() == pytest.approx(0.02) and logs["phy"].item() == 4.0
    assert all(not v.requires_grad for v in logs.values())
    total.backward()
    assert x.grad.item() == pytest.approx(100 * 0.01 + 10 * 2 * 2.0)


def test_zero_weight_never_calls_the_term_and_may_be_missing():
    objective = WeightedSum({"img": 1.0, "aa": 0.0, "vgg": 0})
    total, logs = objective({"img": lambda: torch.tensor(3.0), "aa": never_called})
    assert total.item() == 3.0 and list(logs) == ["img"]


def test_all_zero_gives_a_zero_tensor():
    total, logs = weighted_sum({"a": 0.0}, {"a": never_called})
    assert torch.equal(total, torch.tensor(0.0)) and logs == {}


def test_unknown_and_missing_names_are_named():
    objective = WeightedSum({"img": 1.0, "phy": 2.0, "aa": 0.0})
    with pytest.raises(ValueError, match=r"without a weight: \['sty'\]"):
        objective({"img": torch.tensor(1.0), "phy": torch.tensor(1.0), "sty": never_called})
    with pytest.raises(ValueError, match=r"missing terms with non-zero weight: \['phy'\]"):
        objective({"img": torch.tensor(1.0)})


def test_bad_terms_and_weights():
    with pytest.raises(ValueError, match=r"term 'a' must be a scalar, got shape \(2,\)"):
        weighted_sum({"a": 1.0}, {"a": lambda: torch.ones(2)})
    with pytest.raises(TypeError, match="term 'a'"):
        weighted_sum({"a": 1.0}, {"a": lambda: 1.0})
    with pytest.raises(TypeError, match="term 'a'"):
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
    total, logs = objective({"a": lambda: torch.tensor([[1.5]])})
    assert total.shape == () and logs["a"].shape == ()
    objective.weights["a"] = 0.0
    assert objective.weights == {"a": 2.0}
    assert "a=2" in repr(objective)
