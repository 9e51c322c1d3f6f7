"""Shared pytest configuration."""

from __future__ import annotations

import pytest
from threadpoolctl import threadpool_limits


@pytest.fixture(autouse=True, scope="session")
def _one_blas_thread():
    """Small dense matrices: one BLAS thread is fastest and immune to a busy machine."""
    with threadpool_limits(1):
        yield
