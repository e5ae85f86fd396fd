"""liet: an unsupervised intrinsic image decomposition model zoo (LIET, USI3D, IID-LI).

Example:
    >>> import liet, torch
    >>> "liet" in liet.list_models()
    True
"""

__version__ = "0.1.0"

from .models import create_model, list_models, load_model, save_model  # noqa: E402

__all__ = ["__version__", "create_model", "list_models", "load_model", "save_model"]
