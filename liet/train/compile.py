"""Optional ``torch.compile`` of a model's networks for training (``compile: true``).

:func:`compile_networks` compiles each network of an
:class:`~liet.models.IntrinsicModel` -- every domain's content encoder, style encoder and
generator, the style mappings, merger, densifier and discriminators -- with TorchInductor
(its CPU backend generates C++ and needs a compiler such as gcc). The networks, not the
objective, are compiled, so any set of loss terms works unchanged; the compiled forward
runs in training mode only (evaluation, PNG grids and inference run the eager networks
and compile nothing).

Compilation happens during the first iterations (one graph per network, input shape,
dtype and grad mode; tens of seconds per graph on a small CPU): the trainer logs how long
the first iteration took. Where compiling fails -- no C++ compiler, an unsupported
operation -- the network falls back to eager with a one-line notice and training goes
on; ``torch.compile`` missing altogether gives the same notice at set-up.

Measured on the project's 2-core CPU it does **not** pay for the quick presets
(``benchmarks/RESULTS.md``, "torch.compile"), so every preset leaves it off.
"""

from __future__ import annotations

import shutil
import sys
from collections.abc import Callable
from typing import Any

from torch import nn

from .reuse import generator_parts

__all__ = ["CompiledNetworks", "compile_networks", "compiler_missing"]


def compiler_missing() -> str | None:
    """Why ``torch.compile`` cannot work here (a one-line reason), or ``None``."""
    import torch

    if not hasattr(torch, "compile"):
        return "this torch has no torch.compile"
    import os

    cxx = os.environ.get("CXX")
    if cxx and shutil.which(cxx):
        return None
    if not any(shutil.which(c) for c in ("g++", "c++", "clang++", "gcc", "cc")):
        return "no C++ compiler found (TorchInductor's CPU backend needs one, e.g. gcc)"
    return None


def _networks(model: nn.Module) -> dict[str, nn.Module]:
    nets = dict(generator_parts(model))
    for d, m in getattr(model, "discriminators", {}).items():
        nets[f"D_{d}"] = m
    return nets


class CompiledNetworks:
    """What :func:`compile_networks` did: the networks, the fall-backs, and :meth:`remove`."""

    def __init__(self) -> None:
        self.names: list[str] = []
        self.failed: dict[str, str] = {}
        self._modules: dict[str, nn.Module] = {}

    def remove(self) -> None:
        """Back to the eager networks."""
        for module in self._modules.values():
            if "forward" in vars(module):
                del module.forward
        self._modules.clear()


def _notice(message: str, log: Callable[[str], None] | None) -> None:
    (log or (lambda m: print(m, file=sys.stderr, flush=True)))(message)


def compile_networks(model: nn.Module, log: Callable[[str], None] | None = None,
                     **options: Any) -> CompiledNetworks:
    """Compile ``model``'s networks in place (see the module docstring).

    Args:
        model: an :class:`~liet.models.IntrinsicModel` (other models: nothing is compiled).
        log: where the one-line notices go (default: stderr).
        options: extra ``torch.compile`` keyword arguments (default ``dynamic=False``).

    Returns:
        a :class:`CompiledNetworks`; ``names`` is empty when nothing could be compiled.
    """
    import torch

    report = CompiledNetworks()
    reason = compiler_missing()
    if reason is not None:
        _notice(f"[liet] compile: {reason}; training runs the eager networks", log)
        return report
    options = {"dynamic": False, **options}
    for name, module in _networks(model).items():
        eager = module.forward
        compiled = torch.compile(eager, **options)

        def forward(*args: Any, _m: nn.Module = module, _eager: Callable = eager,
                    _compiled: Callable = compiled, _name: str = name, **kwargs: Any) -> Any:
            if not _m.training or _name in report.failed:
                return _eager(*args, **kwargs)
            try:
                return _compiled(*args, **kwargs)
            except Exception as e:  # noqa: BLE001 - any compiler failure: fall back
                if not _is_compile_error(e):
                    raise
                report.failed[_name] = f"{type(e).__name__}: {str(e).splitlines()[0][:200]}"
                _notice(f"[liet] compile: {_name} failed to compile "
                        f"({report.failed[_name]}); it runs eagerly", log)
                return _eager(*args, **kwargs)

        module.forward = forward  # type: ignore[method-assign]
        report._modules[name] = module
        report.names.append(name)
    return report


def _is_compile_error(e: BaseException) -> bool:
    """A failure of dynamo / inductor / the C++ toolchain (not an error of the model)."""
    mod = type(e).__module__ or ""
    return (mod.startswith(("torch._dynamo", "torch._inductor", "torch._functorch"))
            or type(e).__name__ in ("BackendCompilerFailed", "CppCompileError",
                                    "InductorError", "CalledProcessError"))
