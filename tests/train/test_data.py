"""Training data as a function of (seed, step): resumable without replay."""

from __future__ import annotations

import torch

from liet.train.config import DataConfig
from liet.train.data import StepSampler, build_train_loader, derive_seed
from liet.train.distributed import DistEnv


def test_step_sampler_resumes_without_replay():
    full = list(StepSampler(10, 3, seed=1, rank=0, world_size=1, start_step=0, total_steps=9))
    tail = list(StepSampler(10, 3, seed=1, rank=0, world_size=1, start_step=4, total_steps=9))
    assert len(full) == 27 and tail == full[12:]
    keys = [k for _, k in full]
    assert keys == list(range(27))
    # each epoch is a permutation of the dataset
    assert sorted(i for i, _ in full[:10]) == list(range(10))
    assert [i for i, _ in full[:10]] != [i for i, _ in full[10:20]]


def test_step_sampler_splits_ranks():
    a = list(StepSampler(8, 2, seed=0, rank=0, world_size=2, start_step=0, total_steps=2))
    b = list(StepSampler(8, 2, seed=0, rank=1, world_size=2, start_step=0, total_steps=2))
    assert not {i for i, _ in a} & {i for i, _ in b}
    assert sorted(k for _, k in a + b) == list(range(8))  # unique global sample keys


def test_derive_seed_depends_on_every_key():
    seeds = {derive_seed(0, "augment", k) for k in range(100)}
    assert len(seeds) == 100
    assert derive_seed(0, "a", 1) != derive_seed(0, "b", 1) != derive_seed(1, "a", 1)
    assert derive_seed(5, "x", 3) == derive_seed(5, "x", 3) < 2**63


def _batches(root, start, n, seed=0):
    loader, sampler, _ = build_train_loader(DataConfig(root=str(root), crop=64), DistEnv(), seed,
                                            start, start + n)
    return list(loader), sampler


def test_batches_are_a_function_of_seed_and_step(tiny_data):
    torch.manual_seed(123)
    state = torch.get_rng_state()
    full, sampler = _batches(tiny_data, 0, 5)
    assert torch.equal(torch.get_rng_state(), state)  # the caller's RNG is left alone
    torch.manual_seed(999)  # the global seed does not matter
    tail, _ = _batches(tiny_data, 3, 2)
    for a, b in zip(full[3:], tail):
        for key in ("image", "lidar", "mask", "domain_albedo", "domain_shade"):
            assert torch.equal(a[key], b[key]), key
    other, _ = _batches(tiny_data, 0, 5, seed=1)
    assert not all(torch.equal(a["image"], b["image"]) for a, b in zip(full, other))
    b0 = full[0]
    assert b0["image"].shape == (1, 3, 64, 64) and b0["lidar"].shape == (1, 1, 64, 64)
    assert set(b0["mask"].unique().tolist()) <= {0.0, 1.0}
    assert torch.all(b0["lidar"][b0["mask"] == 0] == 0)
    assert sampler.position(5) == (1, 1)  # 4 training scenes: step 5 is epoch 1, index 1


def test_flat_crops_are_redrawn():
    from liet.data import TrainTransform
    from liet.train.data import TrainingSamples, is_flat

    class Items(list):
        def load(self, i):
            return self[i]

    flat = torch.full((3, 32, 32), 0.4)
    textured = torch.rand(3, 32, 32)
    half = torch.rand(3, 32, 32)
    half[:, :, :20] = 0.5  # many crops of 16 x 16 fall on the flat part
    lidar = torch.zeros(1, 32, 32)
    lidar[..., 20:] = torch.rand(1, 32, 12)
    paired = Items([{"image": half, "lidar": lidar, "mask": (lidar > 0).float(), "name": "a"}])
    domain = [{"image": flat, "name": "f"}] * 3 + [{"image": textured, "name": "t"}]
    samples = TrainingSamples(paired, domain, domain, TrainTransform(crop=16), seed=0,
                              max_redraws=20)
    for key in range(20):
        item = samples[(0, key)]
        assert not is_flat(item["image"]) and not is_flat(item["lidar"])
        assert not is_flat(item["domain_albedo"]) and not is_flat(item["domain_shade"])
        assert torch.equal(item["image"], samples[(0, key)]["image"])  # still deterministic
