"""Training data whose order and augmentation are a function of (seed, step).

Each training step of each process reads ``batch_size`` *samples*; sample ``p`` of rank
``r`` has the global key ``k = p * world_size + r``. Everything random about it is
derived from ``(seed, k)`` alone:

- which paired item: the epoch's permutation of :class:`torch.utils.data.DistributedSampler`
  (``seed``, ``set_epoch(epoch)``), at position ``p mod len`` of this rank's share;
- which albedo and which shade domain sample: drawn with a generator seeded from
  ``(seed, k)``;
- the crop and flip of all three: ``liet.data.TrainTransform`` run under
  ``torch.random.fork_rng`` with the global seed set from ``(seed, k)`` (it draws from
  torch's global generator), which leaves the caller's RNG untouched;
- flat crops (constant in every channel) are redrawn with seeds from
  ``(seed, k, attempt)`` (see :class:`TrainingSamples` for why).

So a resumed run only has to start :class:`StepSampler` at the resumed step: no data is
replayed, worker processes and their seeds play no part, and the batches are exactly
those of an uninterrupted run. Items are dicts: ``image`` (3, H, W), ``lidar`` and
``mask`` (1, H, W) of the paired sample, ``domain_albedo`` and ``domain_shade``
(3, H, W) unpaired samples (all [0, 1], ``crop`` x ``crop``), ``name`` and ``key``.
"""

from __future__ import annotations

import random
import signal
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, DistributedSampler, Sampler

from liet.data import PairedDataset, TrainTransform, domain_dataset, ensure_synthetic_dataset

from .config import DataConfig
from .distributed import DistEnv

__all__ = [
    "FLAT_TOL",
    "StepSampler",
    "TrainingSamples",
    "build_train_loader",
    "derive_seed",
    "is_flat",
    "resolve_data_roots",
]

#: A crop whose every channel has a standard deviation below this (about half an 8-bit
#: level) counts as flat (see :class:`TrainingSamples`).
FLAT_TOL = 2e-3


def derive_seed(seed: int, *keys: int | str) -> int:
    """A 63-bit seed that depends on ``seed`` and every key (strings hashed with CRC32)."""
    words = [int(seed) & 0xFFFFFFFF, (int(seed) >> 32) & 0xFFFFFFFF]
    for k in keys:
        words.append(zlib.crc32(k.encode()) if isinstance(k, str) else int(k) & 0xFFFFFFFF)
        if not isinstance(k, str):
            words.append((int(k) >> 32) & 0xFFFFFFFF)
    lo, hi = np.random.SeedSequence(words).generate_state(2, dtype=np.uint32)
    return (int(hi) << 31 | int(lo) >> 1) & 0x7FFFFFFFFFFFFFFF


def resolve_data_roots(cfg: DataConfig) -> tuple[Path, Path]:
    """``(paired root, domain root)`` of ``cfg``; the embedded synthetic set when unset.

    The domain root is given to ``liet.data.domain_dataset``: a folder holding ``albedo/``
    and ``shade/``, FSVG's layout, or (the default) the paired root, whose ``domains/``
    folder holds them in the synthetic dataset.
    """
    if cfg.root is None:
        root = Path(ensure_synthetic_dataset(lidar=cfg.lidar))
    else:
        root = Path(cfg.root).expanduser()
    domains = Path(cfg.domains).expanduser() if cfg.domains is not None else root
    return root, domains


class _Sized:
    def __init__(self, n: int) -> None:
        self.n = n

    def __len__(self) -> int:
        return self.n


class StepSampler(Sampler[tuple[int, int]]):
    """Yields ``(paired index, sample key)`` for steps ``start_step .. total_steps - 1``.

    Args:
        n_items: size of the paired dataset.
        batch_size: samples per step and process.
        seed: the run's seed.
        rank, world_size: this process and the number of processes.
        start_step, total_steps: the steps to cover.
        shuffle: a new permutation each epoch (else the dataset order).
    """

    def __init__(self, n_items: int, batch_size: int, seed: int, rank: int, world_size: int,
                 start_step: int, total_steps: int, shuffle: bool = True) -> None:
        if n_items < 1:
            raise ValueError("the training set is empty")
        self.batch_size = batch_size
        self.rank, self.world_size = rank, world_size
        self.start_step, self.total_steps = start_step, total_steps
        self._sampler = DistributedSampler(_Sized(n_items), num_replicas=world_size, rank=rank,
                                           shuffle=shuffle, seed=seed, drop_last=False)
        self.per_rank = len(self._sampler)
        self._epoch: int | None = None
        self._order: list[int] = []

    def position(self, step: int) -> tuple[int, int]:
        """``(epoch, index within this rank's epoch)`` of the first sample of ``step``."""
        p = step * self.batch_size
        return p // self.per_rank, p % self.per_rank

    def _index(self, p: int) -> int:
        epoch = p // self.per_rank
        if epoch != self._epoch:
            self._sampler.set_epoch(epoch)
            self._order = list(iter(self._sampler))
            self._epoch = epoch
        return self._order[p % self.per_rank]

    def __iter__(self) -> Iterator[tuple[int, int]]:
        for step in range(self.start_step, self.total_steps):
            for b in range(self.batch_size):
                p = step * self.batch_size + b
                yield self._index(p), p * self.world_size + self.rank

    def __len__(self) -> int:
        return max(0, self.total_steps - self.start_step) * self.batch_size


def is_flat(image: torch.Tensor, tol: float = FLAT_TOL) -> bool:
    """Whether every channel of a (C, H, W) crop is (nearly) constant."""
    return bool(image.flatten(1).std(dim=1).max() < tol)


class TrainingSamples(Dataset):
    """Paired item + one albedo and one shade domain sample per key (see the module doc).

    **Flat crops are redrawn.** A crop whose channels are all constant (a patch of sky, an
    unlit flat wall, a uniform shade sample, a LiDAR crop without returns) makes every instance normalisation of the
    content encoder degenerate: the activations collapse to rounding noise and the
    gradient, multiplied by ``1 / sqrt(eps)`` at each of the encoder's ~11 instance norms,
    overflows to inf/NaN. Such a crop also says nothing about its domain. So each of the
    three crops is redrawn (paired: another crop of the same item, until neither the image
    nor the LiDAR map is flat; domain samples:
    another sample and crop), up to ``max_redraws`` times, with seeds derived from
    ``(seed, key, attempt)`` -- still a function of (seed, step).

    Args:
        paired: a ``liet.data.PairedDataset`` (no transform; ground truth not needed).
        albedo, shade: ``liet.data.domain_dataset`` samples of the unpaired domains (no transform).
        transform: the joint crop/flip, e.g. ``liet.data.TrainTransform(crop=256)``.
        seed: the run's seed.
        max_redraws: attempts per crop before a flat one is accepted.
    """

    def __init__(self, paired: Any, albedo: Any, shade: Any, transform: Any, seed: int,
                 max_redraws: int = 10) -> None:
        self.paired, self.albedo, self.shade = paired, albedo, shade
        self.transform = transform
        self.seed = seed
        self.max_redraws = max_redraws

    def __len__(self) -> int:
        return len(self.paired)

    def _crop(self, item: dict[str, Any], stream: str, key: int, attempt: int) -> dict[str, Any]:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(derive_seed(self.seed, stream, key, attempt))
            return self.transform(item)

    def _domain_sample(self, data: Any, stream: str, key: int) -> torch.Tensor:
        out = None
        for attempt in range(self.max_redraws + 1):
            pick = torch.Generator().manual_seed(derive_seed(self.seed, stream, "pick", key, attempt))
            index = int(torch.randint(len(data), (1,), generator=pick))
            out = self._crop({"image": data[index]["image"]}, stream, key, attempt)["image"]
            if not is_flat(out):
                break
        assert out is not None
        return out

    def __getitem__(self, index_key: tuple[int, int]) -> dict[str, Any]:
        index, key = index_key
        item = self.paired.load(index) if hasattr(self.paired, "load") else self.paired[index]
        item = {k: item[k] for k in ("image", "lidar", "mask", "name")}
        for attempt in range(self.max_redraws + 1):
            paired = self._crop(item, "augment", key, attempt)
            if not (is_flat(paired["image"]) or is_flat(paired["lidar"])):
                break
        # nearest-neighbour resampling keeps the LiDAR map and the mask consistent; re-binarise
        mask = (paired["mask"] > 0.5).to(paired["image"].dtype)
        return {
            "image": paired["image"].contiguous(),
            "lidar": (paired["lidar"] * mask).contiguous(),
            "mask": mask.contiguous(),
            "domain_albedo": self._domain_sample(self.albedo, "albedo", key).contiguous(),
            "domain_shade": self._domain_sample(self.shade, "shade", key).contiguous(),
            "name": item["name"],
            "key": key,
        }


def _init_worker(worker_id: int) -> None:
    """Set up a DataLoader worker: seed numpy and python from its torch seed (set by the
    loader), and leave SIGINT and SIGTERM to the training process.

    Ctrl-C, ``timeout``, ``kill -- -PGID``, systemd and batch schedulers signal every process
    of a run. A worker killed by SIGTERM makes torch raise in the training process at once,
    mid-step, so the run would stop without its checkpoint. Ignoring the signals here lets the
    training process finish the step, save and shut the workers down itself (a worker whose
    parent dies exits on its own within seconds).
    """
    s = torch.initial_seed() % 2**32
    np.random.seed(s)
    random.seed(s)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, signal.SIG_IGN)


def build_train_loader(cfg: DataConfig, env: DistEnv, seed: int, start_step: int,
                       total_steps: int) -> tuple[DataLoader, StepSampler, TrainingSamples]:
    """The training DataLoader of a run, starting at ``start_step``."""
    root, domains = resolve_data_roots(cfg)
    paired = PairedDataset(root, cfg.train_split, ground_truth=False)
    albedo = domain_dataset(domains, "albedo")
    shade = domain_dataset(domains, "shade")
    transform = TrainTransform(crop=cfg.crop, flip=cfg.flip)
    samples = TrainingSamples(paired, albedo, shade, transform, seed)
    sampler = StepSampler(len(paired), cfg.batch_size, seed, env.rank, env.world_size,
                          start_step, total_steps)
    loader = DataLoader(
        samples,
        batch_size=cfg.batch_size,
        sampler=sampler,
        num_workers=cfg.num_workers,
        pin_memory=env.device.type == "cuda",
        worker_init_fn=_init_worker,
        generator=torch.Generator().manual_seed(derive_seed(seed, "loader", env.rank)),
        persistent_workers=False,
    )
    return loader, sampler, samples
