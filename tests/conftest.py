"""Shared test settings: offline hub, one thread, deterministic seeds, the tiny dataset."""

from __future__ import annotations

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import pytest  # noqa: E402
import torch  # noqa: E402

# Tiny test networks run fastest on one thread (and DDP tests start two processes).
torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)
    yield


@pytest.fixture(autouse=True)
def _keep_torch_threads():
    """Recipes run in-process set torch's thread count (threads=1): restore it."""
    n = torch.get_num_threads()
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory):
    """The tiny synthetic dataset of ``tests.train._helpers.tiny_dataset`` (made once)."""
    from tests.train._helpers import tiny_dataset

    return tiny_dataset(tmp_path_factory)
