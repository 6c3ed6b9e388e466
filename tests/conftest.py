"""Fixtures shared by the test files."""

from __future__ import annotations

import pytest


@pytest.fixture()
def one_torch_thread():
    """torch on one thread for the test (restored after): small models train faster so on 2 cores."""
    torch = pytest.importorskip("torch")
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
