import numpy as np
import pytest
import torch

import regrow  # noqa: F401  before any test module loads MuJoCo: EGL renders headless


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Tests run as workers do: one torch thread, so results match across runs."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
