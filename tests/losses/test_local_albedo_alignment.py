"""Local albedo alignment (L_AA on log-ratios of nearby LiDAR points)."""

from __future__ import annotations

import pytest
import torch

from liet.losses import LocalAlbedoAlignmentLoss
from liet.losses.functional import local_albedo_alignment_loss
from liet.losses.local_albedo_alignment import neighbour_offsets


def step_map(h=12, w=12, left=0.6, right=0.6):
    x = torch.full((1, 1, h, w), left)
    x[..., w // 2:] = right
    return x


def test_offsets_cover_each_pair_once():
    offs = neighbour_offsets(2)
    assert len(offs) == len(set(offs)) == 12  # (2*2+1)^2 = 25 offsets, minus (0,0), halved
    assert all((-dy, -dx) not in offs for dy, dx in offs)
    with pytest.raises(ValueError, match="radius"):
        neighbour_offsets(0)


def test_ratio_matches_a_hand_count():
    # 1 x 2 map, one pair (0, 1): |log(a0/a1) - log(l0/l1)|
    a = torch.tensor([[[[0.5, 0.25]]]])
    lid = torch.tensor([[[[0.4, 0.4]]]])
    loss = local_albedo_alignment_loss(a, lid, torch.ones(1, 1, 1, 2), mode="ratio", radius=1)
    assert loss.item() == pytest.approx(abs(torch.log(torch.tensor(2.0)).item()))


@pytest.mark.parametrize("mode", ["ratio", "flat"])
def test_scale_invariant_and_zero_when_aligned(mode):
    g = torch.Generator().manual_seed(0)
    x_rl = torch.rand(2, 3, 10, 10, generator=g) * 0.8 + 0.1
    mask = torch.ones(2, 1, 10, 10)
    same = local_albedo_alignment_loss(x_rl, x_rl, mask, mode=mode)
    scaled = local_albedo_alignment_loss(0.3 * x_rl, x_rl, mask, mode=mode)
    assert scaled.item() == pytest.approx(same.item(), abs=1e-6)
    if mode == "ratio":
        assert same.item() < 1e-6


def test_flat_penalises_a_shadow_edge_but_not_a_material_edge():
    mask = torch.ones(1, 1, 12, 12)
    shadowed = step_map(left=0.6, right=0.2)   # image-path albedo with a shadow step
    flat_lidar = step_map(left=0.5, right=0.5)  # the LiDAR path sees one material
    edge_lidar = step_map(left=0.5, right=0.1)  # the LiDAR path sees a material edge
    shadow = local_albedo_alignment_loss(shadowed, flat_lidar, mask, mode="flat")
    material = local_albedo_alignment_loss(shadowed, edge_lidar, mask, mode="flat")
    clean = local_albedo_alignment_loss(step_map(), flat_lidar, mask, mode="flat")
    assert shadow > 0.1 and material < 1e-3 and clean < 1e-6
    # "ratio" instead asks for the LiDAR's contrast, whatever its sign
    inverted = step_map(left=0.1, right=0.5)
    assert local_albedo_alignment_loss(shadowed, inverted, mask, mode="ratio") > \
        local_albedo_alignment_loss(shadowed, edge_lidar, mask, mode="ratio")


def test_only_masked_pairs_count():
    mask = torch.zeros(1, 1, 12, 12)
    mask[..., :, :4] = 1  # points on the left only, where both maps are flat
    loss = local_albedo_alignment_loss(step_map(left=0.6, right=0.01), step_map(), mask, mode="ratio")
    assert loss.item() < 1e-6


@pytest.mark.parametrize("mode", ["ratio", "flat"])
def test_gradient_reaches_the_image_side_only_and_empty_mask_is_zero(mode):
    x_ri = (torch.rand(1, 3, 8, 8) * 0.8 + 0.1).requires_grad_()
    x_rl = (torch.rand(1, 3, 8, 8) * 0.8 + 0.1).requires_grad_()
    loss = LocalAlbedoAlignmentLoss(mode=mode)(x_ri, x_rl, torch.ones(1, 1, 8, 8))
    loss.backward()
    assert x_ri.grad is not None and x_ri.grad.abs().sum() > 0 and x_rl.grad is None
    x_ri.grad = None
    empty = local_albedo_alignment_loss(x_ri, x_rl, torch.zeros(1, 1, 8, 8), mode=mode)
    empty.backward()
    assert empty.item() == 0 and torch.isfinite(x_ri.grad).all() and x_ri.grad.abs().sum() == 0


@pytest.mark.parametrize("mode", ["ratio", "flat"])
def test_gradcheck(mode):
    torch.manual_seed(1)
    x_ri = (torch.rand(1, 1, 5, 5, dtype=torch.float64) * 0.8 + 0.1).requires_grad_()
    x_rl = torch.rand(1, 1, 5, 5, dtype=torch.float64) * 0.8 + 0.1
    mask = (torch.rand(1, 1, 5, 5) > 0.3).double()
    fn = lambda a: local_albedo_alignment_loss(a, x_rl, mask, mode=mode, radius=2, sigma=0.5)  # noqa: E731
    # |d| is not differentiable at 0: random maps keep every difference away from it
    assert torch.autograd.gradcheck(fn, (x_ri,))


def test_module_equals_function_and_rejects_bad_input():
    x_ri, x_rl = torch.rand(2, 3, 8, 8), torch.rand(2, 3, 8, 8)
    mask = torch.rand(2, 1, 8, 8) > 0.5
    mod = LocalAlbedoAlignmentLoss(mode="flat", radius=2, sigma=0.2)
    assert torch.equal(mod(x_ri, x_rl, mask),
                       local_albedo_alignment_loss(x_ri, x_rl, mask, "flat", 2, 0.2))
    assert "mode='flat'" in repr(mod)
    with pytest.raises(ValueError, match="mode"):
        LocalAlbedoAlignmentLoss(mode="global")
    with pytest.raises(ValueError, match="sigma"):
        LocalAlbedoAlignmentLoss(sigma=0)
    with pytest.raises(ValueError, match="albedo_from_lidar"):
        local_albedo_alignment_loss(x_ri, torch.rand(2, 3, 4, 4), mask)
    with pytest.raises(ValueError, match="mask"):
        local_albedo_alignment_loss(x_ri, x_rl, torch.ones(2, 2, 8, 8))


def test_reductions_agree():
    g = torch.Generator().manual_seed(3)
    x_ri, x_rl = torch.rand(2, 3, 9, 9, generator=g), torch.rand(2, 3, 9, 9, generator=g)
    mask = torch.rand(2, 1, 9, 9, generator=g) > 0.4
    for mode in ("ratio", "flat"):
        total = local_albedo_alignment_loss(x_ri, x_rl, mask, mode=mode, reduction="sum")
        per_point = local_albedo_alignment_loss(x_ri, x_rl, mask, mode=mode, reduction="none")
        assert per_point.shape == (2, 1, 9, 9)
        assert per_point.sum().item() == pytest.approx(total.item(), rel=1e-5)
        assert (per_point[~mask] == 0).all()  # only observed points start a pair
    with pytest.raises(ValueError, match="reduction"):
        local_albedo_alignment_loss(x_ri, x_rl, mask, reduction="max")
