"""Fixtures shared by the grid tests: the 39-bus case and its model are built once."""

from __future__ import annotations

import pytest

from wadc.grid import DynamicModel, linearize, load_case


@pytest.fixture(scope="session")
def ieee39():
    return load_case("ieee39")


@pytest.fixture(scope="session")
def model39(ieee39):
    return DynamicModel(ieee39)


@pytest.fixture(scope="session")
def lin39(model39):
    return linearize(model39)
