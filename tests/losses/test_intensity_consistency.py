import pytest
import torch
from torch.autograd import gradcheck

from liet.losses import IntensityConsistencyLoss
from liet.losses.functional import intensity_consistency_loss


def test_values_by_hand():
    albedo = torch.tensor([1.0, 0.0, 0.0]).reshape(1, 3, 1, 1).expand(1, 3, 1, 3)  # gray 0.299
    lidar = torch.tensor([[[[0.5, 0.2, 0.9]]]])
    mask = torch.tensor([[[[1.0, 1.0, 0.0]]]])
    expected = (abs(0.299 - 0.5) + abs(0.299 - 0.2)) / 2
    value = intensity_consistency_loss(albedo, lidar, mask)
    assert value.item() == pytest.approx(expected, abs=1e-6)
    total = intensity_consistency_loss(albedo, lidar, mask, reduction="sum")
    assert total.item() == pytest.approx(2 * expected, abs=1e-6)


def test_mean_is_pooled_over_the_observed_points_of_the_batch():
    albedo = torch.zeros(2, 1, 1, 4)
    lidar = torch.tensor([[[[1.0, 0.0, 0.0, 0.0]]], [[[0.5, 0.5, 0.5, 0.0]]]])
    mask = torch.tensor([[[[1.0, 0.0, 0.0, 0.0]]], [[[1.0, 1.0, 1.0, 0.0]]]])
    assert intensity_consistency_loss(albedo, lidar, mask).item() == pytest.approx(2.5 / 4)


def test_ignores_unobserved_points():
    albedo, lidar = torch.rand(2, 3, 8, 8), torch.rand(2, 1, 8, 8)
    mask = torch.rand(2, 1, 8, 8) > 0.5
    noisy = torch.where(mask, lidar, torch.rand(2, 1, 8, 8))
    for normalize in (False, True):
        torch.testing.assert_close(
            intensity_consistency_loss(albedo, lidar, mask, normalize),
            intensity_consistency_loss(albedo, noisy, mask, normalize),
        )


def test_normalize_removes_scale_and_offset():
    lidar = torch.rand(2, 1, 8, 8)
    albedo = (0.4 * lidar + 0.3).expand(2, 3, 8, 8)
    mask = torch.rand(2, 1, 8, 8) > 0.3
    assert intensity_consistency_loss(albedo, lidar, mask).item() > 0.05
    value = intensity_consistency_loss(albedo, lidar, mask, normalize=True, eps=1e-10)
    assert value.item() < 1e-4


@pytest.mark.parametrize("normalize", [False, True])
def test_empty_mask(normalize):
    albedo = torch.rand(2, 3, 8, 8, requires_grad=True)
    value = intensity_consistency_loss(
        albedo, torch.rand(2, 1, 8, 8), torch.zeros(2, 1, 8, 8), normalize
    )
    assert value.item() == 0.0
    value.backward()
    assert torch.isfinite(albedo.grad).all() and (albedo.grad == 0).all()


@pytest.mark.parametrize("normalize", [False, True])
def test_gradcheck(normalize):
    albedo = torch.rand(2, 3, 3, 3, dtype=torch.float64, requires_grad=True)
    lidar = torch.rand(2, 1, 3, 3, dtype=torch.float64, requires_grad=True)
    mask = (torch.rand(2, 1, 3, 3) > 0.4).double()
    mask[:, :, 0, :2] = 1.0
    fn = lambda a, b: intensity_consistency_loss(a, b, mask, normalize)  # noqa: E731
    assert gradcheck(fn, (albedo, lidar))


@pytest.mark.parametrize("normalize", [False, True])
@pytest.mark.parametrize("reduction", ["mean", "sum", "none"])
def test_reductions_and_module_equals_function(normalize, reduction):
    albedo, lidar = torch.rand(2, 3, 8, 8), torch.rand(2, 1, 8, 8)
    mask = (torch.rand(2, 1, 8, 8) > 0.5).float()
    none = intensity_consistency_loss(albedo, lidar, mask, normalize, reduction="none")
    assert none.shape == (2, 1, 8, 8) and (none * (1 - mask)).abs().sum() == 0
    torch.testing.assert_close(
        intensity_consistency_loss(albedo, lidar, mask, normalize), none.sum() / mask.sum()
    )
    torch.testing.assert_close(
        IntensityConsistencyLoss(normalize, reduction=reduction)(albedo, lidar, mask),
        intensity_consistency_loss(albedo, lidar, mask, normalize, reduction=reduction),
    )


def test_gray_albedo_accepted():
    gray, lidar, mask = torch.rand(1, 1, 4, 4), torch.rand(1, 1, 4, 4), torch.ones(1, 1, 4, 4)
    expected = (gray - lidar).abs().mean()
    torch.testing.assert_close(intensity_consistency_loss(gray, lidar, mask), expected)


def test_invalid_inputs():
    albedo, mask = torch.rand(1, 3, 4, 4), torch.ones(1, 1, 4, 4)
    with pytest.raises(
        ValueError, match=r"lidar must have shape \(B, 1, H, W\), got \(1, 3, 4, 4\)"
    ):
        intensity_consistency_loss(albedo, torch.rand(1, 3, 4, 4), mask)
    with pytest.raises(ValueError, match=r"\(1, 3, 4, 4\) and \(1, 1, 4, 2\)"):
        intensity_consistency_loss(albedo, torch.rand(1, 1, 4, 4), torch.ones(1, 1, 4, 2))
    with pytest.raises(ValueError, match=r"albedo must have shape"):
        intensity_consistency_loss(torch.rand(1, 2, 4, 4), torch.rand(1, 1, 4, 4), mask)


def test_albedo_gamma_compares_in_linear_light():
    """A gamma-encoded albedo of the LiDAR's linear reflectance scores 0 once decoded with the
    same gamma, and clearly not as given; the gradient flows through the decoding."""
    lidar = torch.rand(2, 1, 8, 8) * 0.8 + 0.05
    mask = torch.rand(2, 1, 8, 8) > 0.3
    encoded = (lidar ** (1 / 2.2)).expand(2, 3, 8, 8).clone().requires_grad_(True)
    assert intensity_consistency_loss(encoded, lidar, mask).item() > 0.1
    decoded = intensity_consistency_loss(encoded, lidar, mask, albedo_gamma=2.2)
    assert decoded.item() < 1e-5
    torch.testing.assert_close(
        IntensityConsistencyLoss(albedo_gamma=2.2)(encoded, lidar, mask), decoded)
    torch.testing.assert_close(  # the power is applied before gray-scaling
        intensity_consistency_loss(encoded * 0.9, lidar, mask, albedo_gamma=2.0),
        intensity_consistency_loss((encoded * 0.9) ** 2, lidar, mask))
    intensity_consistency_loss(encoded * 0.9, lidar, mask, albedo_gamma=2.2).backward()
    assert torch.isfinite(encoded.grad).all() and encoded.grad.abs().sum() > 0
    black = torch.zeros(1, 3, 2, 2, requires_grad=True)  # clamped: a finite gradient at 0
    intensity_consistency_loss(black, torch.rand(1, 1, 2, 2), torch.ones(1, 1, 2, 2),
                               albedo_gamma=2.2).backward()
    assert torch.isfinite(black.grad).all()
    for bad in (0.0, -1.0):
        with pytest.raises(ValueError, match="albedo_gamma must be positive"):
            intensity_consistency_loss(encoded, lidar, mask, albedo_gamma=bad)
        with pytest.raises(ValueError, match="albedo_gamma must be positive"):
            IntensityConsistencyLoss(albedo_gamma=bad)
    assert "albedo_gamma=2.2" in repr(IntensityConsistencyLoss(albedo_gamma=2.2))


def test_true_albedo_scores_near_zero_only_in_linear_light(tmp_path, capsys):
    """benchmarks/ic_on_true_albedo.py on the ideal sensor (the gray linear albedo at the
    points): the stored, gamma-encoded true albedo is far from the LiDAR as given and ~0 once
    decoded with the data's 2.2, where an albedo at half the brightness scores worse; as given,
    the absolute term prefers the darker albedo to the truth."""
    from benchmarks.ic_on_true_albedo import ic_on_true_albedo, main
    from liet.data import ensure_synthetic_dataset

    root = ensure_synthetic_dataset(tmp_path / "ideal", n_train=1, n_test=2, n_domain=1,
                                    height=64, width=80, progress=False, lidar="ideal")
    true = ic_on_true_albedo(root, (1.0, 2.2))
    half = ic_on_true_albedo(root, (1.0, 2.2), scale=0.5)
    assert true[2.2, False] < 0.02 and true[1.0, False] > 0.1
    assert half[2.2, False] > 5 * true[2.2, False]
    assert half[1.0, False] < true[1.0, False]
    assert true[2.2, True] < true[1.0, True]
    assert main([str(root), "--gammas", "2.2"]) == 0
    assert f"| 2.2 | {true[2.2, False]:.4f} | {half[2.2, False]:.4f} |" in capsys.readouterr().out
    with pytest.raises(ValueError, match="gammas must be > 0"):
        ic_on_true_albedo(root, (0.0,))
    with pytest.raises(ValueError, match=r"scale must be in \(0, 1\]"):
        ic_on_true_albedo(root, scale=1.5)


def test_sensor_error_copy_tells_a_copied_sensor_from_the_truth(tmp_path, capsys):
    """benchmarks/sensor_error_copy.py: an albedo made from the raw-return sensor itself
    (decoded, it equals L at the points) copies the sensor's error (rank corr. ~1, same
    |log error|); the true albedo with independent noise does not (corr. ~0, its own small
    error); a model reading the ideal sensor is scored against the intensity sensor's error."""
    from benchmarks.sensor_error_copy import main, sensor_error_copy
    from liet.data import ensure_synthetic_dataset

    kw = dict(n_train=1, n_test=2, n_domain=1, height=64, width=80, progress=False)
    raw = ensure_synthetic_dataset(tmp_path / "intensity", lidar="intensity", **kw)
    ideal = ensure_synthetic_dataset(tmp_path / "ideal", lidar="ideal", **kw)

    def copy(item):
        return item["lidar"].clamp_min(1e-6).expand(3, -1, -1) ** (1 / 2.2)

    gen = torch.Generator().manual_seed(0)

    def noisy_truth(item):
        noise = torch.exp(0.2 * torch.randn(item["albedo"].shape[-2:], generator=gen))
        return (item["albedo"] * noise).clamp(0, 1)

    copied = sensor_error_copy(raw, copy, every=1)
    assert copied["corr"] > 0.95 and copied["images"] == 2
    assert copied["albedo_log_error"] == pytest.approx(copied["sensor_log_error"], abs=1e-3)
    assert copied["sensor_log_error"] > 0.2  # the raw return is no albedo
    # the truth at half its brightness, as stored: the ratio is 0.5 at every point
    half = sensor_error_copy(raw, lambda item: item["albedo"] * 0.5, every=1)
    assert half["brightness"] == pytest.approx(0.5, abs=1e-4)
    own = sensor_error_copy(raw, noisy_truth, every=1)
    assert abs(own["corr"]) < 0.3 and own["albedo_log_error"] < copied["albedo_log_error"]
    # the ideal sensor's LiDAR, read through ``input_root``, is the truth: no error to copy
    read_ideal = sensor_error_copy(raw, copy, input_root=ideal, every=1)
    assert abs(read_ideal["corr"]) < 0.3 and read_ideal["albedo_log_error"] < 0.05
    with pytest.raises(ValueError, match="every must be >= 1"):
        sensor_error_copy(raw, copy, every=0)
    with pytest.raises(ValueError, match="gamma must be > 0"):
        sensor_error_copy(raw, copy, gamma=0)

    from liet.models import create_model, save_model

    ckpt = tmp_path / "iid_li.safetensors"
    save_model(create_model("iid_li", dim=8, style_dim=4, mlp_dim=16, n_layer=2, dis_dim=8), ckpt)
    assert main([str(raw), str(ckpt), "--input", str(ideal), "--every", "1"]) == 0
    out = capsys.readouterr().out
    assert "| rank corr. |" in out and f"| {ckpt} |" in out and out.rstrip().endswith("| 2 |")
