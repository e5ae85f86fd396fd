from __future__ import annotations

import pytest

from tests.train._helpers import tiny_dataset


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory):
    return tiny_dataset(tmp_path_factory)
