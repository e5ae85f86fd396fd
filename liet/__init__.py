"""liet: an unsupervised intrinsic image decomposition model zoo (LIET, USI3D, IID-LI).

The top-level entry points are imported lazily, so ``import liet.losses`` does not load
the models.

Example:
    >>> import liet
    >>> "liet" in liet.list_models()
    True
"""

from __future__ import annotations

__version__ = "0.1.0"

_LAZY = {"create_model", "list_models", "load_model", "save_model"}

__all__ = ["__version__", *sorted(_LAZY)]


def __getattr__(name: str):
    if name in _LAZY:
        # Lazy on purpose: `import liet.losses` (a library others use alone) then loads no
        # model code; liet.models adds 0.36-0.47 s (scipy for the baselines) to its 3.4 s.
        from . import models

        return getattr(models, name)
    raise AttributeError(f"module 'liet' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | _LAZY)
