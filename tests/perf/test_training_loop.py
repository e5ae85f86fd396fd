"""What the training loop does for speed changes nothing it computes: a prefetching data
worker gives the same batches, the garbage-collector settings are restored."""

from __future__ import annotations

import gc

import torch

from liet.train.config import DataConfig
from liet.train.data import build_train_loader
from liet.train.distributed import DistEnv
from liet.train.trainer import quiet_gc
from tests.train._helpers import CONFIGS


def test_a_data_worker_prefetches_the_same_batches(tiny_data):
    """data.num_workers=1 (the quick presets) loads the next batch in a worker process
    while the step runs; the batches are those of num_workers=0."""
    def batches(workers):
        cfg = DataConfig(root=str(tiny_data), crop=64, num_workers=workers)
        return list(build_train_loader(cfg, DistEnv(), 0, 2, 6)[0])

    inline, prefetched = batches(0), batches(1)
    assert len(inline) == len(prefetched) == 4
    for a, b in zip(inline, prefetched):
        for key in ("image", "lidar", "mask", "domain_albedo", "domain_shade", "key"):
            assert torch.equal(a[key], b[key]), key


def test_quick_presets_prefetch_with_one_worker():
    from liet.train.config import load_yaml

    for name in ("usi3d", "iid_li", "liet"):
        assert load_yaml(CONFIGS / f"{name}_quick.yaml")["data"]["num_workers"] == 1, name


def test_quiet_gc_freezes_and_restores():
    before = gc.get_threshold()
    with quiet_gc(threshold=12_345):
        assert gc.get_threshold()[0] == 12_345
        assert gc.get_freeze_count() > 0
        cycle: list = []
        cycle.append(cycle)  # a cycle made while training is still collected
        del cycle
        assert gc.collect() >= 1
    assert gc.get_threshold() == before
    assert gc.get_freeze_count() == 0
