from __future__ import annotations

import pytest
import torch

from tests.train._helpers import tiny_dataset


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory):
    return tiny_dataset(tmp_path_factory)


@pytest.fixture(autouse=True)
def _keep_torch_threads():
    """Recipes run in-process set torch's thread count (threads=1): restore it."""
    n = torch.get_num_threads()
    yield
    torch.set_num_threads(n)
