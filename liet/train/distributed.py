"""Multi-process data-parallel training under ``torchrun``.

``torchrun --nproc_per_node=N recipes/liet.py ...`` starts N processes and sets
``RANK``/``WORLD_SIZE``/``LOCAL_RANK``/``MASTER_ADDR``/``MASTER_PORT``;
:func:`init_distributed` reads them and joins the process group (NCCL on CUDA, gloo on
CPU). Without them it returns a single-process :class:`DistEnv` and nothing else
changes. There is no home-made process spawning.

Why gradients are all-reduced by hand instead of wrapping in ``DistributedDataParallel``:
the objectives call a dozen sub-networks through the model's methods (``encode``,
``decode``, ``discriminate``, ...), not one ``forward``; the GAN has two optimisers over
disjoint parameter sets, and some parameters are unused in some configurations (e.g.
D_L and D_I without LIET's ILC paths). DDP's reducer assumes one forward per backward
over one module. Instead, after each backward :func:`all_reduce_gradients` averages the
gradients of all parameters of the step's optimiser that received one (the same set on
every rank, since every rank runs the same code on the same config), in flat buckets.
The initial parameters are broadcast from rank 0 (:func:`broadcast_module`), so all
ranks hold identical weights throughout; :func:`parameter_checksum` lets tests and
``check_sync=true`` verify it.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import Tensor, nn

from liet.runtime import resolve_device

__all__ = [
    "DistEnv",
    "all_reduce_gradients",
    "all_reduce_mean",
    "barrier",
    "broadcast_module",
    "broadcast_object",
    "destroy_distributed",
    "gather_objects",
    "init_distributed",
    "parameter_checksum",
    "resolve_device",
]

_BUCKET_BYTES = 32 * 1024 * 1024


@dataclass(frozen=True)
class DistEnv:
    """Where this process stands: its rank, the world size and its device."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    device: torch.device = torch.device("cpu")
    backend: str | None = None

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """Rank 0: the only process that logs, saves and shows progress."""
        return self.rank == 0


def _bind_default_group_arguments() -> None:
    """Import ``torch.distributed.nn.functional`` while no process group exists.

    Its functions take ``group=group.WORLD`` as a default argument, bound once, when the
    module is first imported. ``torch._dynamo`` imports it, and torchvision (the VGG of
    L_VGG) and ``torch.compile`` import ``torch._dynamo`` lazily, i.e. after the group was
    made. Imported then, ten default arguments hold the live group: ``destroy_process_group``
    cannot free it, gloo's three threads run on to interpreter exit, and there the group's
    late teardown now and then aborts the process ("terminate called without an active
    exception", exit -6, after the run finished and saved). Imported first, the defaults
    bind the placeholder (``None``) and the group dies with ``destroy_distributed``.
    """
    import torch.distributed.nn.functional  # noqa: F401


def init_distributed(device: str = "auto") -> DistEnv:
    """Join the torchrun process group if the environment says so; pick the device."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    dev = resolve_device(device, local_rank)
    if world <= 1:
        return DistEnv(device=dev)
    backend = "nccl" if dev.type == "cuda" else "gloo"
    _bind_default_group_arguments()
    if not dist.is_initialized():
        kwargs = {"device_id": dev} if dev.type == "cuda" else {}
        dist.init_process_group(backend=backend, rank=rank, world_size=world, **kwargs)
    return DistEnv(rank, world, local_rank, dev, backend)


def destroy_distributed() -> None:
    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


def barrier(env: DistEnv) -> None:
    if env.distributed:
        dist.barrier()


def broadcast_object(env: DistEnv, obj: object) -> object:
    """Rank 0's ``obj`` on every rank."""
    if not env.distributed:
        return obj
    box = [obj]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def gather_objects(env: DistEnv, obj: object) -> list[object]:
    """Every rank's ``obj``, in rank order, on every rank."""
    if not env.distributed:
        return [obj]
    out: list[object] = [None] * env.world_size
    dist.all_gather_object(out, obj)
    return out


@torch.no_grad()
def broadcast_module(env: DistEnv, module: nn.Module) -> None:
    """Copy rank 0's parameters and buffers to every rank."""
    if not env.distributed:
        return
    for t in [*module.parameters(), *module.buffers()]:
        dist.broadcast(t.data, src=0)


def _buckets(tensors: list[Tensor]) -> Iterable[list[Tensor]]:
    bucket: list[Tensor] = []
    size = 0
    for t in tensors:
        if bucket and (size + t.numel() * t.element_size() > _BUCKET_BYTES or t.dtype != bucket[0].dtype):
            yield bucket
            bucket, size = [], 0
        bucket.append(t)
        size += t.numel() * t.element_size()
    if bucket:
        yield bucket


@torch.no_grad()
def all_reduce_gradients(env: DistEnv, parameters: Iterable[nn.Parameter]) -> None:
    """Average the ``.grad`` of ``parameters`` over all ranks (those with a gradient only).

    Parameters without a gradient stay without one, so Adam skips them on every rank (no
    weight decay on unused parameters). Bucketed: one flat all-reduce per ~32 MiB.
    """
    if not env.distributed:
        return
    grads = [p.grad for p in parameters if p.grad is not None]
    for bucket in _buckets(grads):
        flat = torch.cat([g.reshape(-1) for g in bucket])
        dist.all_reduce(flat, op=dist.ReduceOp.SUM)
        flat.div_(env.world_size)
        offset = 0
        for g in bucket:
            n = g.numel()
            g.copy_(flat[offset : offset + n].view_as(g))
            offset += n


def all_reduce_mean(env: DistEnv, values: Tensor) -> Tensor:
    """The mean of ``values`` over all ranks (a NaN on any rank propagates to all)."""
    if not env.distributed:
        return values
    values = values.clone()
    dist.all_reduce(values, op=dist.ReduceOp.SUM)
    return values / env.world_size


@torch.no_grad()
def parameter_checksum(module: nn.Module) -> str:
    """SHA-256 over the exact bytes of every parameter and buffer, in state-dict order."""
    h = hashlib.sha256()
    for name, t in module.state_dict().items():
        h.update(name.encode())
        flat = t.detach().to("cpu").contiguous().reshape(-1)
        h.update(flat.view(torch.uint8).numpy().tobytes() if flat.numel() else b"")
    return h.hexdigest()
