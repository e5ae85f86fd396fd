"""Test set-up for liet.losses: no network, deterministic."""

import os

# timm must never try to reach the Hugging Face hub; set before timm is imported.
os.environ["HF_HUB_OFFLINE"] = "1"

import pytest  # noqa: E402
import torch  # noqa: E402


@pytest.fixture(autouse=True)
def _seed() -> None:
    torch.manual_seed(0)
