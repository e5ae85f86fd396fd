"""Where and how tensors are computed: the device choice and the precision context.

Training (:mod:`liet.train`), evaluation (:mod:`liet.eval`) and inference
(:mod:`liet.inference`) all take a device spec and a precision from their config or
command line; this module turns them into a :class:`torch.device` and an autocast
context, the same way everywhere.

``precision="auto"`` is bf16 where the device computes it natively and fp32 elsewhere:
on a CPU whose oneDNN has no bf16 kernels (AVX2-only x86, e.g. AMD EPYC before Zen 4)
bf16 autocast is emulated and a quick-preset iteration takes ~10x as long as in fp32
(benchmarks/RESULTS.md), so asking for bf16 there explicitly prints a one-time notice.

Example:
    >>> import torch
    >>> resolve_device("cpu")
    device(type='cpu')
    >>> with autocast(torch.device("cpu"), "bf16"):
    ...     y = torch.nn.functional.linear(torch.rand(2, 4), torch.rand(3, 4))
    >>> y.dtype
    torch.bfloat16
    >>> resolve_precision("auto", "cpu") in PRECISIONS
    True
"""

from __future__ import annotations

import contextlib
import sys

import torch

__all__ = ["DeviceError", "PRECISIONS", "PRECISION_CHOICES", "autocast", "native_bf16",
           "resolve_device", "resolve_precision"]

#: The precisions a model runs in: fp32, or bf16 autocast of the forward passes.
PRECISIONS = ("fp32", "bf16")
#: What configs and command lines accept: a precision, or ``auto`` (:func:`resolve_precision`).
PRECISION_CHOICES = ("auto", *PRECISIONS)

_warned_emulated: set[str] = set()  # devices whose emulated-bf16 notice was printed


class DeviceError(ValueError):
    """A device spec that cannot be used here (malformed, or CUDA without a GPU)."""


def resolve_device(device: str | torch.device | None = "auto", local_rank: int = 0) -> torch.device:
    """The :class:`torch.device` of a spec.

    Args:
        device: ``"auto"`` or ``None`` (CUDA when available, else CPU), ``"cpu"``,
            ``"cuda"`` (``cuda:<local_rank>``) or ``"cuda:N"``, or a :class:`torch.device`.
        local_rank: the process's local rank under ``torchrun`` (picks the GPU of ``"cuda"``).

    A CUDA device is made the current one (``torch.cuda.set_device``).

    Raises:
        DeviceError: a malformed spec, or CUDA asked for where no CUDA GPU is available.
    """
    spec = "auto" if device is None else str(device)
    if spec == "auto":
        spec = "cuda" if torch.cuda.is_available() else "cpu"
    if spec == "cuda":
        spec = f"cuda:{local_rank}"
    try:
        dev = torch.device(spec)
    except RuntimeError as e:
        raise DeviceError(f"device {spec!r}: not a device (use auto, cpu, cuda or cuda:N)") from e
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise DeviceError(f"device {spec!r}: CUDA is not available here (use cpu or auto)")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise DeviceError(f"device {spec!r}: only {torch.cuda.device_count()} CUDA device(s)")
        torch.cuda.set_device(dev)
    elif dev.type != "cpu":
        raise DeviceError(f"device {spec!r}: only cpu and cuda devices are supported")
    return dev


def native_bf16(device: torch.device | str) -> bool:
    """Whether ``device`` computes bf16 natively: a CUDA GPU that supports it
    (``torch.cuda.is_bf16_supported``, Ampere and later), or a CPU whose oneDNN has bf16
    kernels (AVX-512 or AMX on x86). ``False`` elsewhere (AVX2-only CPUs emulate bf16)."""
    dev = torch.device(device)
    try:
        if dev.type == "cuda":
            return bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported())
        if dev.type == "cpu":
            return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):  # a build without oneDNN / without the query
        return False
    return False


def resolve_precision(precision: str, device: torch.device | str) -> str:
    """The precision (one of :data:`PRECISIONS`) that ``precision`` means on ``device``.

    ``auto``: ``bf16`` where :func:`native_bf16`, else ``fp32``. ``fp32`` and ``bf16``
    are kept as asked; ``bf16`` on a CPU that emulates it prints a one-time notice on
    stderr (it runs, ~10x slower than fp32 on such a CPU).

    Raises:
        ValueError: ``precision`` is not one of :data:`PRECISION_CHOICES`.
    """
    if precision not in PRECISION_CHOICES:
        raise ValueError(f"precision {precision!r}: expected one of {', '.join(PRECISION_CHOICES)}")
    if precision == "auto":
        return "bf16" if native_bf16(device) else "fp32"
    dev = torch.device(device)
    if precision == "bf16" and dev.type == "cpu" and "cpu" not in _warned_emulated \
            and not native_bf16(dev):
        _warned_emulated.add("cpu")
        print(f"[liet] notice: precision bf16 on a CPU without native bf16 kernels (torch: "
              f"{torch.backends.cpu.get_cpu_capability()}, no AVX-512/AMX): autocast is "
              "emulated and ~10x slower than fp32 here; precision=auto picks fp32 on such CPUs",
              file=sys.stderr, flush=True)
    return precision


def autocast(device: torch.device | str, precision: str) -> contextlib.AbstractContextManager:
    """The context the forward passes run under: ``bf16`` autocast, or nothing for ``fp32``
    (``auto``: :func:`resolve_precision`).

    Raises:
        ValueError: ``precision`` is not one of :data:`PRECISION_CHOICES`.
    """
    precision = resolve_precision(precision, device)
    if precision == "fp32":
        return contextlib.nullcontext()
    device_type = torch.device(device).type
    return torch.autocast(device_type=device_type, dtype=torch.bfloat16)
